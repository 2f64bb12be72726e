#!/usr/bin/python3
"""Loss terms and d(total)/d(param) of one batch, as the C++ trainer's smodp_trainer_parity
computes them, for the parity test.

  parity.py --params p.safetensors --batch b.safetensors --out grads.safetensors
            --losses losses.json [--double] [--config tiny|file.json]

The batch file holds F32 images [B, V*Nf, S, S, 3] (0..255, image = view*n_frames + frame),
proprio [B, P] raw, goal [B, U], x0 [B, H, A] normalised, eps [B, H, A], t [B] (integer
steps stored as floats), skill [B, U] (unit) and, optionally, weight [B] (each sample's L_diff
weight). x_t = sqrt(abar_t) x0 + sqrt(1-abar_t) eps.
"""

import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import torch  # noqa: E402

from smodp_torch import checkpoint, config, diffusion, losses, safetensors  # noqa: E402

BATCH_KEYS = ("images", "proprio", "goal", "x0", "eps", "t", "skill")


def load_batch(path, cfg, dtype):
    tensors, _ = safetensors.read(path)
    for k in BATCH_KEYS:
        if k not in tensors:
            raise SystemExit(f"parity: {path} has no tensor '{k}'")
    b = {k: tensors[k].to(dtype) for k in BATCH_KEYS}
    B = b["t"].shape[0]
    N, S = cfg.n_views * cfg.n_frames, cfg.image_size
    want = {"images": (B, N, S, S, 3), "proprio": (B, cfg.proprio_dim), "goal": (B, cfg.text_dim),
            "x0": (B, cfg.horizon, cfg.action_dim), "eps": (B, cfg.horizon, cfg.action_dim),
            "skill": (B, cfg.text_dim)}
    for k, shape in want.items():
        if tuple(b[k].shape) != shape:
            raise SystemExit(f"parity: batch tensor '{k}' has shape {list(b[k].shape)}, "
                             f"expected {list(shape)}")
    t = tensors["t"].double()
    if (t != t.round()).any() or (t < 0).any() or (t >= cfg.train_steps).any():
        raise SystemExit("parity: t must hold integer steps in [0, train_steps)")
    b["t"] = t.long()
    if "weight" in tensors:
        if tuple(tensors["weight"].shape) != (B,):
            raise SystemExit(f"parity: batch tensor 'weight' has shape "
                             f"{list(tensors['weight'].shape)}, expected [{B}]")
        b["weight"] = tensors["weight"].to(dtype)
    return b


def noisy_actions(cfg, x0, eps, t):
    # The coefficients in double, rounded to the working dtype, then one multiply-add.
    ab = torch.from_numpy(diffusion.alphas_cumprod(cfg))[t]
    a = ab.sqrt().to(x0.dtype)[:, None, None]
    s = (1.0 - ab).sqrt().to(x0.dtype)[:, None, None]
    return a * x0 + s * eps


def run(model, batch):
    cfg = model.cfg
    x_t = noisy_actions(cfg, batch["x0"], batch["eps"], batch["t"])
    out = model(batch["images"], batch["proprio"], batch["goal"], x_t, batch["t"])
    ab = torch.from_numpy(diffusion.alphas_cumprod(cfg))[batch["t"]]
    target = diffusion.prediction_target(cfg, batch["x0"], batch["eps"], ab)
    return losses.total_loss(cfg, out, target, batch["skill"], batch.get("weight"))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--params", required=True)
    ap.add_argument("--batch", required=True)
    ap.add_argument("--out", required=True, help="gradients (.safetensors, F32)")
    ap.add_argument("--losses", required=True, help="loss terms (.json)")
    ap.add_argument("--double", action="store_true", help="compute in float64")
    ap.add_argument("--config", help="config when the checkpoint stores none")
    a = ap.parse_args(argv)
    dtype = torch.float64 if a.double else torch.float32
    override = config.load(a.config) if a.config else None
    model, _ = checkpoint.load_model(a.params, override, dtype)
    batch = load_batch(a.batch, model.cfg, dtype)
    total, terms = run(model, batch)
    total.backward()
    grads = []
    for name, p in model.trainable():
        g = p.grad if p.grad is not None else torch.zeros_like(p)
        grads.append((name, g.float()))
    safetensors.write(a.out, grads)
    result = {"total": float(total)}
    result.update({k: float(v) for k, v in terms.items()})
    with open(a.losses, "w") as f:
        json.dump(result, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
