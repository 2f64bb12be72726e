#!/usr/bin/python3
"""Parity of the C++ trainer core with the PyTorch reference: on a random checkpoint and a
random batch, every loss term and every gradient tensor of smodp_trainer_parity (float32)
must agree with trainer/torch/parity.py (float64, the more exact oracle).

Criterion: for each gradient tensor, max |g_cpp - g_ref| <= 1e-4 * max |g_ref| (relative to
the tensor's own max-abs), the denominator floored at 1e-4 * the largest max-abs over all
tensors so that gradients that are zero in exact arithmetic (the attention key biases:
softmax ignores a shift of all scores) compare their round-off on the model's scale;
each loss term within 1e-4 relative (absolute 1e-6 near 0). The float32 reference is held
to the same bound, so a failure points at the side that drifted.

  parity_test.py --smodp path/to/smodp [--cpp path/to/smodp_trainer_parity]
Exits 77 (skipped) when either binary is missing.
"""

import json
import os
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402

import torch  # noqa: E402

from smodp_torch import checkpoint, config, diffusion, losses, safetensors  # noqa: E402
import parity  # noqa: E402

REL = 1e-4
VARIANTS = [("block", "skill", {}), ("causal", "skill", {}), ("full", "skill", {}),
            ("block", "noise", {}), ("causal", "dense", {}), ("full", "noise", {}),
            ("block", "skill", {"tokens_per_view": 1, "pool_cells": 4}),
            ("block", "skill", {"prediction": "v"}),
            ("block", "skill", {"goal_film": True}),
            ("block", "skill", {"load_balance": "context_and_chunks"})]
PARITY_PY = os.path.join(common.TORCH_DIR, "parity.py")


def run_side(cmd, params, batch, tag, tmp, extra=()):
    out = os.path.join(tmp, f"grads_{tag}.safetensors")
    loss = os.path.join(tmp, f"losses_{tag}.json")
    r = subprocess.run(cmd + ["--params", params, "--batch", batch, "--out", out,
                              "--losses", loss, *extra], capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"{tag} failed ({r.returncode}):\n{r.stdout}\n{r.stderr}")
    with open(loss) as f:
        return safetensors.read(out)[0], json.load(f)


def run_inprocess(params, batch, double):
    """parity.py's computation without a new interpreter (torch's import dominates)."""
    import torch
    dtype = torch.float64 if double else torch.float32
    model, _ = checkpoint.load_model(params, None, dtype)
    total, terms = parity.run(model, parity.load_batch(batch, model.cfg, dtype))
    total.backward()
    grads = {n: (p.grad if p.grad is not None else torch.zeros_like(p)).float()
             for n, p in model.trainable()}
    losses = {"total": float(total), **{k: float(v) for k, v in terms.items()}}
    return grads, losses


def compare(name, ref, got, errors):
    (rg, rl), (gg, gl) = ref, got
    for k in ("total", "diff", "lb", "inter", "intra"):
        a, b = rl[k], gl[k]
        if abs(a - b) > REL * max(abs(a), 1e-2):
            errors.append(f"{name}: loss '{k}' {b!r} vs reference {a!r}")
    if set(rg) != set(gg):
        errors.append(f"{name}: gradient tensors differ: missing {sorted(set(rg) - set(gg))[:5]},"
                      f" extra {sorted(set(gg) - set(rg))[:5]}")
        return 0.0
    scale = max(float(t.abs().max()) if t.numel() else 0.0 for t in rg.values())
    worst = 0.0
    for k, r in rg.items():
        g = gg[k]
        if tuple(g.shape) != tuple(r.shape):
            errors.append(f"{name}: '{k}' shape {list(g.shape)} vs {list(r.shape)}")
            continue
        denom = max(float(r.abs().max()), 1e-4 * scale, 1e-30)
        err = float((g.double() - r.double()).abs().max()) / denom
        worst = max(worst, err)
        if err > REL:
            errors.append(f"{name}: gradient '{k}' relative error {err:.2e} > {REL:g} "
                          f"(max-abs {float(r.abs().max()):.3e})")
    return worst


def main():
    smodp, cpp = common.arg("--smodp"), common.arg("--cpp")
    if not smodp or not os.path.exists(smodp):
        print("SKIP: the smodp binary is not built (needed for smodp init)")
        return common.SKIP
    if not cpp or not os.path.exists(cpp):
        print("SKIP: smodp_trainer_parity is not built, nothing to compare with")
        return common.SKIP
    errors = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, (attention, routing, extra) in enumerate(VARIANTS):
            name = "/".join([attention, routing,
                             *(k if v is True else str(v) for k, v in extra.items())])
            d = common.variant("tiny", attention, routing, **extra)
            cfg_path = common.write_config(d, os.path.join(tmp, f"cfg{i}.json"))
            params = os.path.join(tmp, f"params{i}.safetensors")
            common.smodp_init(smodp, cfg_path, params, seed=100 + i)
            common.perturb_checkpoint(params, seed=i)
            cfg = config.from_dict(d)
            b = common.random_batch(cfg, 6, seed=i)
            if i == len(VARIANTS) - 1:  # the last variant also weighs L_diff per sample
                ab = torch.from_numpy(diffusion.alphas_cumprod(cfg))[b["t"].long()]
                b["weight"] = losses.x0_weight(ab, 10.0).float()
                name += "/x0 weight"
            batch = common.write_batch(b, os.path.join(tmp, f"batch{i}.safetensors"))
            ref = run_inprocess(params, batch, True)
            if i == 0:  # the command-line tool itself, once
                f32 = run_side([sys.executable, PARITY_PY], params, batch, "f32", tmp)
            else:
                f32 = run_inprocess(params, batch, False)
            got = run_side([cpp], params, batch, f"cpp{i}", tmp)
            w32 = compare(name + " (torch float32)", ref, f32, errors)
            wc = compare(name + " (C++)", ref, got, errors)
            print(f"{name}: losses {json.dumps(ref[1])}; worst gradient error C++ {wc:.2e}, "
                  f"torch float32 {w32:.2e}")
    for e in errors:
        print("FAIL", e)
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
