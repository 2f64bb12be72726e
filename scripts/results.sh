#!/usr/bin/env bash
# The comparisons of docs/results.md on the simulated robot, on one dataset and one budget:
#   multi: SMoDP (skill routing) vs noise routing vs dense, and SMoDP without InterCL or IntraCL;
#   ood:   transfer with 1, 5 and 10 demonstrations per task, frozen experts (skill predictor
#          and routers trained from the multi SMoDP model) vs training from scratch.
# Every model is converted with int8 experts and evaluated closed loop. Results go to
# OUT/results.json and a Markdown table on stdout.
#
# Usage: scripts/results.sh [SMODP_BINARY]
# Environment: CONFIG (tiny), STEPS (6000), OOD_STEPS (1500), DEMOS (20), EPISODES (5),
#              OUT (out/results), DATA (a multi dataset to reuse; collected if absent).
set -euo pipefail
cd "$(dirname "$0")/.."
SMODP=${1:-build/release/apps/smodp/smodp}
CONFIG=${CONFIG:-tiny}
STEPS=${STEPS:-6000}
OOD_STEPS=${OOD_STEPS:-1500}
DEMOS=${DEMOS:-20}
EPISODES=${EPISODES:-5}
OUT=${OUT:-out/results}
DATA=${DATA:-$OUT/data_multi}
mkdir -p "$OUT"

log() { printf '\n== %s\n' "$*"; }

if [ ! -f "$DATA/annotations.json" ]; then
  log "collecting multi ($DEMOS demos per task)"
  "$SMODP" sim collect --suite multi --demos "$DEMOS" --image-size 64 --out "$DATA"
fi

# A config file derived from the built-in one: key=value pairs (JSON values) replaced.
derive() {
  local name=$1
  shift
  /usr/bin/python3 - "models/configs/$CONFIG.json" "$OUT/$name.json" "$name" "$@" <<'EOF'
import json, sys
src, dst, name, *pairs = sys.argv[1:]
c = json.load(open(src))
c["name"] = name
for p in pairs:
    k, v = p.split("=", 1)
    c[k] = json.loads(v)
json.dump(c, open(dst, "w"), indent=2)
EOF
}

# train NAME CONFIG_FILE DATA STEPS [extra train args...]: trains, converts, remembers the
# trainable parameter count.
train() {
  local name=$1 cfg=$2 data=$3 steps=$4
  shift 4
  local run=$OUT/$name
  if [ -f "$run/policy.smodp" ]; then return; fi
  log "training $name ($steps steps)"
  "$SMODP" train --config "$cfg" --data "$data" --annotations "$data/annotations.json" \
    --steps "$steps" --batch 32 --lr 3e-4 --save-every 0 --out "$run" "$@" 2>&1 |
    tee "$run.train.log" | grep -E "trainable|steps in|^\[#{24}\]" || true
  "$SMODP" convert "$run/model.safetensors" -o "$run/policy.smodp" --quantize experts \
    --tasks "$run/tasks.json" --skills "$run/skills.json" >/dev/null
}

evaluate() {
  local name=$1 suite=$2
  local run=$OUT/$name
  if [ -f "$run/eval_$suite.json" ]; then return; fi
  log "evaluating $name on $suite ($EPISODES episodes per task)"
  "$SMODP" eval --model "$run/policy.smodp" --suite "$suite" --episodes "$EPISODES" \
    --json "$run/eval_$suite.json" --quiet
}

derive smodp
derive noise 'routing="noise"'
derive dense 'routing="dense"'
derive no_inter 'lambda_inter=0'
derive no_intra 'lambda_intra=0'
for v in smodp noise dense no_inter no_intra; do
  train "$v" "$OUT/$v.json" "$DATA" "$STEPS"
  evaluate "$v" multi
done

for n in 1 5 10; do
  d=$OUT/data_ood_$n
  if [ ! -f "$d/annotations.json" ]; then
    log "collecting ood ($n demos per task)"
    "$SMODP" sim collect --suite ood --demos "$n" --image-size 64 --out "$d" --seed 17 --quiet
  fi
  train "ood${n}_frozen" "$OUT/smodp.json" "$d" "$OOD_STEPS" \
    --init-from "$OUT/smodp/model.safetensors" --freeze experts
  evaluate "ood${n}_frozen" ood
  train "ood${n}_scratch" "$OUT/smodp.json" "$d" "$OOD_STEPS"
  evaluate "ood${n}_scratch" ood
done

/usr/bin/python3 - "$OUT" <<'EOF'
import glob, json, os, re, sys
out = sys.argv[1]
rows = {}
for log in sorted(glob.glob(os.path.join(out, "*.train.log"))):
    name = os.path.basename(log)[: -len(".train.log")]
    text = open(log, errors="replace").read()
    m = re.search(r"(\d+) trainable of (\d+) parameters", text)
    r = {"trainable": int(m.group(1)), "parameters": int(m.group(2))} if m else {}
    for suite in ("multi", "ood"):
        p = os.path.join(out, name, f"eval_{suite}.json")
        if os.path.exists(p):
            e = json.load(open(p))
            r[suite] = {"success_rate": e["success_rate"], "episodes": e.get("episodes")}
    rows[name] = r
json.dump(rows, open(os.path.join(out, "results.json"), "w"), indent=2)
print("| run | trainable parameters | suite | success |")
print("|---|---|---|---|")
for name, r in rows.items():
    for suite in ("multi", "ood"):
        if suite in r:
            print(f"| {name} | {r.get('trainable', '?')} | {suite} | "
                  f"{100 * r[suite]['success_rate']:.1f}% of {r[suite]['episodes']} |")
EOF
