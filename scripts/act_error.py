#!/usr/bin/env python3
"""Chunk error of quantised model files against the float32 path (`smodp act --fp32` on a
--quantize none file) on the same --random observation and --seed, seeds 1..SEEDS: max
|a - a_fp32| and RMS over the chunk's actions, the largest z_hat difference, and whether the
routed experts agree. Usage: scripts/act_error.py SMODP FP32_MODEL SEEDS MODEL..."""
import json, math, subprocess, sys

smodp, ref, seeds, models = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4:]

def act(model, seed, fp32):
    cmd = [smodp, "act", "--model", model, "--random", "--seed", str(seed)] + (["--fp32"] if fp32 else [])
    return json.loads(subprocess.run(cmd, capture_output=True, text=True, check=True).stdout)

rows = {m: [] for m in models}
for seed in range(1, seeds + 1):
    want = act(ref, seed, True)
    a0 = [x for row in want["actions"] for x in row]
    for m in models:
        got = act(m, seed, False)
        a1 = [x for row in got["actions"] for x in row]
        d = [abs(x - y) for x, y in zip(a0, a1)]
        rms = math.sqrt(sum(x * x for x in d) / len(d))
        zd = max(abs(x - y) for x, y in zip(want["z_hat"], got["z_hat"]))
        same = got["experts"] == want["experts"]
        rows[m].append((max(d), rms, zd, same))
for m, r in rows.items():
    mx = sorted(x[0] for x in r); rm = sorted(x[1] for x in r)
    print(f"{m}: seeds 1..{seeds}: max|da| median {mx[len(mx)//2]:.4g} worst {mx[-1]:.4g}; "
          f"rms median {rm[len(rm)//2]:.4g} worst {rm[-1]:.4g}; max|dz_hat| worst {max(x[2] for x in r):.3g}; "
          f"same experts in {sum(x[3] for x in r)}/{len(r)} chunks")
