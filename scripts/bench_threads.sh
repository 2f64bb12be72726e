#!/bin/bash
# One thread against two on one model, in alternated rounds (one process per measurement), so
# that a noisy machine shifts both sides alike. Prints the medians of the rounds and of the
# per-round ratios; with a second tool (an earlier build), its two-thread figure is measured in
# the same rounds.
#   bash scripts/bench_threads.sh MODEL [CHUNKS=100] [ROUNDS=8] [SMODP=build/apps/smodp/smodp] [OTHER_SMODP]
set -euo pipefail
if [ $# -lt 1 ] || [ "$1" = "-h" ] || [ "$1" = "--help" ]; then
  sed -n '2,6p' "$0" | sed 's/^# \{0,1\}//'
  exit 0
fi
model=$1
chunks=${2:-100}
rounds=${3:-8}
tool=${4:-build/apps/smodp/smodp}
other=${5:-}
[ -f "$model" ] || { echo "bench_threads: no model file $model" >&2; exit 2; }
[ -x "$tool" ] || { echo "bench_threads: no smodp tool at $tool (build first, or pass its path)" >&2; exit 2; }
median_of() {
  "$1" bench --model "$model" --threads "$2" --chunks "$chunks" --json |
    python3 -c 'import json, sys; d = json.load(sys.stdin); print(d["median_ms"], d["p99_ms"])'
}
# What the figures belong to: the CPU, its vector features and the kernel path the tool picks.
echo "cpu: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ //'), $(nproc) cores"
echo "features: $(grep -m1 '^flags' /proc/cpuinfo | tr ' ' '\n' | grep -E '^(avx2|avx512f|avx512_vnni|avx_vnni|asimddp)$' | tr '\n' ' ')"
"$tool" bench --model "$model" --chunks 1 --json |
  python3 -c 'import json, sys; d = json.load(sys.stdin); print("kernel:", d["kernel"], " model:", d["model"])'
echo "load average: $(cut -d' ' -f1-3 /proc/loadavg)"
for _ in $(seq "$rounds"); do
  line="$(median_of "$tool" 1) $(median_of "$tool" 2)"
  [ -n "$other" ] && line="$line $(median_of "$other" 2)"
  echo "$line"
done | python3 -c '
import statistics as st, sys
rows = [list(map(float, l.split())) for l in sys.stdin if l.strip()]
med = lambda k: st.median(r[k] for r in rows)
print("rounds %d, median (p99) ms" % len(rows))
print("  1 thread   %8.3f (%.3f)" % (med(0), med(1)))
print("  2 threads  %8.3f (%.3f)   2 threads / 1 thread %.3f" % (med(2), med(3), st.median(r[2] / r[0] for r in rows)))
if len(rows[0]) > 4:
    print("  other tool, 2 threads %8.3f (%.3f)   this / other %.3f" % (med(4), med(5), st.median(r[2] / r[4] for r in rows)))
'
