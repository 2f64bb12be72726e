#!/usr/bin/python3
"""The full DDIM inference of one chunk, traced, for comparison with `smodp act --trace`.

  forward_trace.py --params ck.safetensors --seed S [--obs-seed S2] [--task TEXT]
                   --out trace.json [--double]

The observation is the one `smodp act --random --seed S` builds (the same counter-based
words), the goal the lexical embedding of --task (zeros without it), the initial noise
models::initial_noise(S). The JSON has the runtime trace's fields: "noise", "z_hat",
"routing" [{step (-1: fixed for the chunk), layer, logits, experts, gates}], "steps"
[{step, timestep, eps, x}], plus "actions" (de-normalised, H x A) and "experts" per layer.
"""

import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from smodp_torch import checkpoint, diffusion, text  # noqa: E402


def random_observation(cfg, seed):
    """images [N, S, S, 3] uint8 and proprio [P] as smodp act --random builds them."""
    n, px = cfg.n_views * cfg.n_frames, cfg.image_size * cfg.image_size * 3
    w = diffusion.noise_words(seed ^ 0x5EED, 0, n * px)
    images = (w >> np.uint64(56)).astype(np.uint8).reshape(n, cfg.image_size, cfg.image_size, 3)
    pw = diffusion.noise_words(seed ^ 0xF00D, 0, cfg.proprio_dim)
    proprio = ((pw >> np.uint64(11)).astype(np.float64) * 2.0 ** -53 * 2 - 1).astype(np.float32)
    return images, proprio


def trace_chunk(model, images, proprio, goal, seed, dtype=torch.float32):
    cfg = model.cfg
    noise = torch.from_numpy(diffusion.initial_noise(seed, cfg.horizon * cfg.action_dim))
    noise = noise.reshape(1, cfg.horizon, cfg.action_dim)
    img = torch.from_numpy(images.astype(np.float32))[None].to(dtype)
    tr = {}
    x0 = model.sample(img, torch.from_numpy(proprio)[None].to(dtype),
                      torch.from_numpy(goal)[None].to(dtype), noise.to(dtype), trace=tr)
    actions = model.denormalize(x0)[0].float()

    def flat(t):
        return [float(v) for v in t.reshape(-1).float()]

    routing, x = [], noise.double()
    steps = []
    ab = diffusion.alphas_cumprod(cfg)
    ratio = cfg.train_steps // cfg.infer_steps
    for i, st in enumerate(tr["steps"]):
        if cfg.has_moe and (cfg.routing == "noise" or i == 0):
            for l, info in enumerate(st["layers"]):
                p = torch.softmax(info["logits"][0].double() / cfg.router_temperature, -1)
                order = torch.sort(p, descending=True, stable=True).indices[:cfg.top_k]
                routing.append({"step": i if cfg.routing == "noise" else -1, "layer": l,
                                "logits": flat(info["logits"][0]),
                                "experts": [int(e) for e in order],
                                "gates": [float(info["gates"][0, e]) for e in order]})
        s = st["t"]
        x = diffusion.ddim_step(float(ab[s]), float(ab[s - ratio]) if s >= ratio else 1.0,
                                st["eps"].double(), x.to(dtype), cfg.prediction).double()
        steps.append({"step": i, "timestep": s, "eps": flat(st["eps"]), "x": flat(x)})
    experts = [r["experts"] for r in routing if r["step"] in (-1, cfg.infer_steps - 1)]
    return {"model": cfg.name, "seed": seed, "noise": flat(noise), "z_hat": flat(tr["z_hat"]),
            "routing": routing, "steps": steps, "experts": experts,
            "actions": [[float(v) for v in row] for row in actions]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--params", required=True)
    ap.add_argument("--seed", type=int, required=True, help="seed of the chunk's initial noise")
    ap.add_argument("--obs-seed", type=int, help="seed of the random observation (default --seed)")
    ap.add_argument("--task", default="", help="instruction; its lexical embedding is the goal")
    ap.add_argument("--out", required=True)
    ap.add_argument("--double", action="store_true")
    a = ap.parse_args(argv)
    dtype = torch.float64 if a.double else torch.float32
    model, _ = checkpoint.load_model(a.params, None, dtype)
    cfg = model.cfg
    images, proprio = random_observation(cfg, a.seed if a.obs_seed is None else a.obs_seed)
    goal = text.lexical_embedding(a.task, cfg.text_dim) if a.task else np.zeros(cfg.text_dim, np.float32)
    tr = trace_chunk(model, images, proprio, goal, a.seed, dtype)
    with open(a.out, "w") as f:
        json.dump(tr, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
