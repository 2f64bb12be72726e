#!/usr/bin/env python3
"""Alternates `smodp bench` over model files in one run (each round benches every file once, in
order), so the load of a shared machine falls on all of them alike, and prints each file's
median of the per-run medians, p99s and floors and the median of its per-round ratios to the
first file. Usage: scripts/bench_pairs.py SMODP ROUNDS CHUNKS MODEL..."""
import json, subprocess, sys, statistics as st

smodp, rounds, chunks, models = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4:]
runs = {m: [] for m in models}
for r in range(rounds):
    for m in models:
        out = subprocess.run([smodp, "bench", "--model", m, "--chunks", chunks, "--json"],
                             capture_output=True, text=True, check=True).stdout
        j = json.loads(out)
        runs[m].append(j)
        print(f"round {r} {m}: median {j['median_ms']:.3f} ms p99 {j['p99_ms']:.3f} floor {j['floor_ms']:.3f}", flush=True)
base = models[0]
for m in models:
    med = [j["median_ms"] for j in runs[m]]
    ratio = [a["median_ms"] / b["median_ms"] for a, b in zip(runs[m], runs[base])]
    j0 = runs[m][0]
    print(f"{m}: median of {rounds} medians {st.median(med):.3f} ms (range {min(med):.3f}-{max(med):.3f}), "
          f"p99 {st.median([j['p99_ms'] for j in runs[m]]):.3f} ms, floor {st.median([j['floor_ms'] for j in runs[m]]):.3f} ms, "
          f"weight_bytes {j0['weight_bytes']}, file {j0['file_bytes']}, rss growth {st.median([j['rss_growth_bytes'] for j in runs[m]])/2**20:.1f} MiB, "
          f"ratio to {base} (median of pairs) {st.median(ratio):.3f}")
