#!/usr/bin/env bash
# This runtime against other engines on the same weights and observation, in one run:
# rounds alternate the engines (each round runs every engine once, the order reversed on
# every other round) so that the load of a shared machine falls on all of them alike.
#
#   - this runtime, `smodp bench`, one thread: int8 experts (--quantize experts), every
#     linear int8 (--quantize all), float32 (--quantize none, --fp32);
#   - ONNX Runtime (Node.js, optional) on the graphs of trainer/torch/export_onnx.py, the
#     sampler loop of tests/bench/ort_bench.mjs, one and two threads (two: with ONNX
#     Runtime's default spinning workers and with workers that sleep, which a shared machine
#     favours), and the unrolled chunk graph, one thread, for models under 200 MB;
#   - PyTorch on the CPU, float32 and dynamic int8 Linear layers (trainer/torch/bench_torch.py),
#     one thread.
#
# Weights: `smodp init --seed 1` of each config. Observation: the one `smodp bench` builds
# (noise-word images, proprio 0.1, goal (i mod 7) 0.05 - 0.15), fed to ONNX Runtime as JSON;
# bench_torch.py draws its own from its seed (latency does not depend on the values). ONNX
# Runtime's chunk is checked against `smodp act --fp32` on that observation first.
#
# Usage: scripts/bench_peers.sh [SMODP_BINARY]
# Environment: CONFIGS ("edge paper"), ROUNDS (3), CHUNKS (20; paper: PAPER_CHUNKS, 8),
#              OUT (out/peers), PEERS_DIR (~/.cache/smodp-peers: where onnxruntime-node is
#              installed with `npm install --ignore-scripts`; NO_ORT=1 skips it).
# Writes OUT/peers.json (every round and the summary) and OUT/peers.md (the table, printed).
# Not part of CI: it takes minutes and measures the machine it runs on.
set -euo pipefail
cd "$(dirname "$0")/.."
SMODP=$(realpath "${1:-build/release/apps/smodp/smodp}")
CONFIGS=${CONFIGS:-edge paper}
ROUNDS=${ROUNDS:-3}
CHUNKS=${CHUNKS:-20}
PAPER_CHUNKS=${PAPER_CHUNKS:-8}
OUT=${OUT:-out/peers}
PEERS_DIR=${PEERS_DIR:-$HOME/.cache/smodp-peers}
PY=/usr/bin/python3
T=trainer/torch
[ -x "$SMODP" ] || { echo "bench_peers: no smodp binary at $SMODP" >&2; exit 2; }
mkdir -p "$OUT"
RES=$OUT/rounds.jsonl
: > "$RES"
log() { echo "bench_peers: $*" >&2; }

# ONNX Runtime is optional: without npm or the package the run goes on without it.
ORT=1
if [ "${NO_ORT:-0}" = 1 ]; then
  ORT=0; log "ONNX Runtime skipped (NO_ORT=1)"
elif ! command -v node > /dev/null || ! command -v npm > /dev/null; then
  ORT=0; log "ONNX Runtime skipped: node or npm is not installed"
elif [ ! -d "$PEERS_DIR/node_modules/onnxruntime-node" ]; then
  mkdir -p "$PEERS_DIR"
  log "installing onnxruntime-node into $PEERS_DIR"
  if ! (cd "$PEERS_DIR" && npm install --ignore-scripts --no-audit --no-fund onnxruntime-node \
          > npm-install.log 2>&1); then
    ORT=0; log "ONNX Runtime skipped: npm install failed (see $PEERS_DIR/npm-install.log)"
  fi
fi
if [ "$ORT" = 1 ] && ! SMODP_ORT_DIR=$PEERS_DIR node -e \
    "require('module').createRequire('$PEERS_DIR/index.js')('onnxruntime-node')" 2> /dev/null; then
  ORT=0; log "ONNX Runtime skipped: onnxruntime-node does not load on this machine"
fi
if ! $PY -c "import onnx" 2> /dev/null; then
  ORT=0; log "ONNX Runtime skipped: python3-onnx (the exporter's dependency) is missing"
fi

record() {  # record CONFIG ENGINE THREADS ROUND JSON
  $PY -c 'import json,sys; r=json.loads(sys.argv[5]); print(json.dumps({"config":sys.argv[1],
"engine":sys.argv[2],"threads":int(sys.argv[3]),"round":int(sys.argv[4]),
"median_ms":r["median_ms"],"p99_ms":r["p99_ms"]}))' "$@" >> "$RES"
}

uptime > "$OUT/load_start.txt"
for cfg in $CONFIGS; do
  W=$OUT/$cfg
  mkdir -p "$W"
  n=$CHUNKS
  [ "$cfg" = paper ] && n=$PAPER_CHUNKS
  log "$cfg: weights, conversions and export"
  [ -f "$W/ck.safetensors" ] || "$SMODP" init --config "$cfg" --seed 1 -o "$W/ck.safetensors" > /dev/null
  for q in experts all none; do
    [ -f "$W/$q.smodp" ] || "$SMODP" convert "$W/ck.safetensors" -o "$W/$q.smodp" --quantize "$q" \
      --created-utc 2026-01-01T00:00:00Z > /dev/null
  done
  if [ "$ORT" = 1 ] && [ ! -f "$W/onnx/denoiser.onnx" ]; then
    unroll=
    [ "$(stat -c %s "$W/ck.safetensors")" -lt 200000000 ] && unroll=--unroll
    $PY $T/export_onnx.py --params "$W/ck.safetensors" --out "$W/onnx" $unroll > /dev/null
  fi
  if [ "$ORT" = 1 ]; then
    # The observation of `smodp bench` and the noise of seed 0, as JSON for ort_bench.mjs and
    # `smodp act --obs`.
    $PY - "$W/ck.safetensors" "$W/obs.json" << 'EOF'
import json, sys
sys.path.insert(0, "trainer/torch")
import numpy as np
from smodp_torch import checkpoint, diffusion
cfg = checkpoint.read(sys.argv[1])[0]
px = cfg.image_size * cfg.image_size * 3
images = [(diffusion.noise_words(i, 0, px) >> np.uint64(56)).astype(int).tolist()
          for i in range(cfg.n_views * cfg.n_frames)]
goal = [float(np.float32((i % 7) * 0.05) - np.float32(0.15)) for i in range(cfg.text_dim)]
with open(sys.argv[2], "w") as f:
    json.dump({"images": images, "proprio": [0.1] * cfg.proprio_dim, "embedding": goal,
               "noise": diffusion.initial_noise(0, cfg.horizon * cfg.action_dim).tolist()}, f)
EOF
    "$SMODP" act --model "$W/none.smodp" --fp32 --obs "$W/obs.json" --seed 0 > "$W/act_fp32.json" 2> /dev/null
    SMODP_ORT_DIR=$PEERS_DIR node tests/bench/ort_bench.mjs --dir "$W/onnx" --obs "$W/obs.json" \
      --chunks 1 --warmup 0 > "$W/ort_check.json"
    $PY -c 'import json,sys,numpy as np
a=np.array(json.load(open(sys.argv[1]))["actions"]).reshape(-1)
b=np.array(json.load(open(sys.argv[2]))["actions"]).reshape(-1)
print(json.dumps({"max_abs_diff_ort_vs_runtime_fp32": float(np.abs(a-b).max())}))' \
      "$W/ort_check.json" "$W/act_fp32.json" > "$W/ort_agreement.json"
    log "$cfg: ONNX Runtime vs smodp act --fp32: $(cat "$W/ort_agreement.json")"
  fi

  engines=(rt_experts rt_all rt_fp32 torch)
  if [ "$ORT" = 1 ]; then
    engines+=(ort1 ort2 ort2_nospin)
    [ -f "$W/onnx/chunk.onnx" ] && engines+=(ort_unrolled)
  fi
  for r in $(seq 1 "$ROUNDS"); do
    order=("${engines[@]}")
    if [ $((r % 2)) = 0 ]; then
      order=(); for ((i = ${#engines[@]} - 1; i >= 0; --i)); do order+=("${engines[$i]}"); done
    fi
    log "$cfg: round $r/$ROUNDS: ${order[*]} ($(uptime | sed 's/.*load/load/'))"
    for e in "${order[@]}"; do
      case $e in
        rt_experts) record "$cfg" "smodp int8 experts" 1 "$r" \
          "$("$SMODP" bench --model "$W/experts.smodp" --threads 1 --chunks "$n" --json)" ;;
        rt_all) record "$cfg" "smodp all int8" 1 "$r" \
          "$("$SMODP" bench --model "$W/all.smodp" --threads 1 --chunks "$n" --json)" ;;
        rt_fp32) record "$cfg" "smodp float32" 1 "$r" \
          "$("$SMODP" bench --model "$W/none.smodp" --fp32 --threads 1 --chunks "$n" --json)" ;;
        torch)
          j=$(OMP_NUM_THREADS=1 $PY $T/bench_torch.py --params "$W/ck.safetensors" --threads 1 \
                --repeats "$n" --warmup 1)
          record "$cfg" "PyTorch float32" 1 "$r" "$($PY -c 'import json,sys; print(json.dumps(json.loads(sys.argv[1])["fp32"]))' "$j")"
          record "$cfg" "PyTorch dynamic int8" 1 "$r" "$($PY -c 'import json,sys; print(json.dumps(json.loads(sys.argv[1])["int8_dynamic"]))' "$j")" ;;
        ort1|ort2) th=${e#ort}
          record "$cfg" "ONNX Runtime float32" "$th" "$r" "$(SMODP_ORT_DIR=$PEERS_DIR node \
            tests/bench/ort_bench.mjs --dir "$W/onnx" --obs "$W/obs.json" --threads "$th" --chunks "$n")" ;;
        ort2_nospin)
          record "$cfg" "ONNX Runtime float32, workers sleep" 2 "$r" "$(SMODP_ORT_DIR=$PEERS_DIR node \
            tests/bench/ort_bench.mjs --dir "$W/onnx" --obs "$W/obs.json" --threads 2 --chunks "$n" --no-spin)" ;;
        ort_unrolled)
          record "$cfg" "ONNX Runtime float32, unrolled graph" 1 "$r" "$(SMODP_ORT_DIR=$PEERS_DIR node \
            tests/bench/ort_bench.mjs --dir "$W/onnx" --obs "$W/obs.json" --threads 1 --chunks "$n" --unrolled)" ;;
      esac
    done
  done
done
uptime > "$OUT/load_end.txt"

$PY - "$OUT" "$ORT" << 'EOF'
import json, os, platform, statistics, subprocess, sys
out, ort = sys.argv[1], sys.argv[2] == "1"
rows = [json.loads(l) for l in open(os.path.join(out, "rounds.jsonl"))]
cpu = {}
for line in open("/proc/cpuinfo"):
    k, _, v = line.partition(":")
    if k.strip() in ("model name", "flags") and k.strip() not in cpu:
        cpu[k.strip()] = v.strip()
simd = [f for f in cpu.get("flags", "").split() if f.startswith(("avx", "fma", "f16c", "amx"))]
summary, order = {}, []
for r in rows:
    key = (r["config"], r["engine"], r["threads"])
    if key not in summary:
        summary[key] = {"median": [], "p99": []}
        order.append(key)
    summary[key]["median"].append(r["median_ms"])
    summary[key]["p99"].append(r["p99_ms"])
table = []
for key in order:
    s = summary[key]
    base = summary.get((key[0], "smodp int8 experts", 1))
    med = statistics.median(s["median"])
    ratio = med / statistics.median(base["median"]) if base else None
    table.append({"config": key[0], "engine": key[1], "threads": key[2], "median_ms": med,
                  "p99_ms": max(s["p99"]), "ratio_to_smodp_int8_experts": ratio,
                  "round_medians_ms": s["median"]})
agree = {}
for cfg in sorted({r["config"] for r in rows}):
    p = os.path.join(out, cfg, "ort_agreement.json")
    if os.path.exists(p):
        agree[cfg] = json.load(open(p))["max_abs_diff_ort_vs_runtime_fp32"]
meta = {"date_utc": subprocess.run(["date", "-u", "+%Y-%m-%d %H:%M"], capture_output=True,
                                   text=True).stdout.strip(),
        "cpu": cpu.get("model name"), "cores": os.cpu_count(), "simd_flags": simd,
        "kernel": platform.release(),
        "load_start": open(os.path.join(out, "load_start.txt")).read().strip(),
        "load_end": open(os.path.join(out, "load_end.txt")).read().strip(),
        "onnxruntime": ort, "ort_vs_runtime_fp32_max_abs": agree}
json.dump({"meta": meta, "summary": table, "rounds": rows},
          open(os.path.join(out, "peers.json"), "w"), indent=1)
md = [f"Measured {meta['date_utc']} UTC on {meta['cpu']} ({meta['cores']} cores; "
      f"{' '.join(simd)}).", "",
      f"Load at start: `{meta['load_start']}`; at end: `{meta['load_end']}`.", "",
      "| config | engine | threads | median ms | p99 ms | ratio to smodp int8 experts |",
      "|---|---|---|---|---|---|"]
for t in table:
    ratio = "-" if t["ratio_to_smodp_int8_experts"] is None else f"{t['ratio_to_smodp_int8_experts']:.2f}"
    md.append(f"| {t['config']} | {t['engine']} | {t['threads']} | {t['median_ms']:.2f} | "
              f"{t['p99_ms']:.2f} | {ratio} |")
md.append("")
md.append("Median of the rounds' medians; p99 is the largest round's p99.")
if not ort:
    md.append("ONNX Runtime was not available in this run (see the script's messages).")
for cfg, d in agree.items():
    md.append(f"{cfg}: ONNX Runtime's chunk vs `smodp act --fp32`, max abs difference {d:.1e}.")
open(os.path.join(out, "peers.md"), "w").write("\n".join(md) + "\n")
print("\n".join(md))
EOF
