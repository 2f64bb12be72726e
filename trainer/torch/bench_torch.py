#!/usr/bin/python3
"""PyTorch CPU latency of one action chunk (10 DDIM steps, the context computed once per
chunk as the runtime does), float32 and with torch.quantization.quantize_dynamic (int8
Linear layers), on one thread. Prints JSON with median and p99 milliseconds per chunk.

  bench_torch.py --params ck.safetensors [--repeats 20] [--warmup 2] [--threads 1]
"""

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from smodp_torch import checkpoint, diffusion, tensors  # noqa: E402


def time_chunks(model, inputs, repeats, warmup):
    with torch.inference_mode():
        for _ in range(warmup):
            model.sample(*inputs)
        ms = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            model.sample(*inputs)
            ms.append((time.perf_counter() - t0) * 1e3)
    ms = np.array(ms)
    return {"median_ms": round(float(np.median(ms)), 3),
            "p99_ms": round(float(np.percentile(ms, 99)), 3),
            "min_ms": round(float(ms.min()), 3), "repeats": int(len(ms))}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--params", required=True)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip-int8", action="store_true")
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    model, _ = checkpoint.load_model(a.params)
    model.eval()
    cfg = model.cfg
    g = torch.Generator().manual_seed(a.seed)
    N, S = cfg.n_views * cfg.n_frames, cfg.image_size
    noise = torch.from_numpy(diffusion.initial_noise(a.seed, cfg.horizon * cfg.action_dim))
    inputs = (torch.randint(0, 256, (1, N, S, S, 3), generator=g).float(),
              torch.randn(1, cfg.proprio_dim, generator=g), torch.randn(1, cfg.text_dim, generator=g),
              noise.reshape(1, cfg.horizon, cfg.action_dim))
    result = {"config": cfg.name, "parameters": tensors.parameter_count(cfg),
              "threads": a.threads, "torch": torch.__version__,
              "steps": cfg.infer_steps, "fp32": time_chunks(model, inputs, a.repeats, a.warmup)}
    if not a.skip_int8:
        q = torch.quantization.quantize_dynamic(model, {torch.nn.Linear}, dtype=torch.qint8)
        with torch.inference_mode():
            ref, got = model.sample(*inputs), q.sample(*inputs)
        result["int8_dynamic"] = time_chunks(q, inputs, a.repeats, a.warmup)
        result["int8_dynamic"]["max_abs_diff_vs_fp32"] = round(float((ref - got).abs().max()), 5)
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
