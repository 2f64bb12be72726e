#!/usr/bin/env bash
# The bimanual robot's whole chain (docs/results.md, "The bimanual robot"): collect, train the
# aloha_edge config, convert (int8 experts and float32), evaluate both closed loop, profile
# the routing on the demonstrations and time a chunk. A training of hours runs in stretches:
# with STRETCH=SEC the training call stops after SEC seconds with a checkpoint and the script
# exits with status 75; the same command again resumes it (finished stages are not redone):
#   until STRETCH=3600 scripts/bimanual.sh build/release/apps/smodp/smodp; [ $? -ne 75 ]; do :; done
#
# Usage: scripts/bimanual.sh [SMODP_BINARY]
# Environment: OUT (out/bimanual), DATA (OUT/data; collected if it has no annotations.json),
#              DEMOS (100 per task), STEPS (20000), STRETCH (0 = train to the end), SEED (0),
#              THREADS (2), WORKERS (collection processes, 0 = one per core),
#              LOAD_BALANCE (context_and_chunks; "tokens" is the config's own), LAMBDA_LB (0.1),
#              EPISODES (10 per task), N_EXEC (actions executed per chunk; 4),
#              TOKENS_PER_VIEW (vision tokens per camera, a square; 0 = the config's own),
#              POOL_CELLS (pooled cells per camera, side by side in its tokens; 0 = a token
#              per cell; docs/model.md §2), PREDICTION (the head's target: epsilon, the
#              config's own, or v; docs/model.md §9),
#              PROPRIO_DROPOUT (share of training samples without proprio; 0),
#              AUGMENT (1: random-shift augmentation; 0: none), X0_WEIGHT_CAP (1: the plain
#              eps loss; docs/model.md §10), FIRST_SKILL_REPEAT (1; docs/data.md),
#              INIT_FROM (a checkpoint to start from; none).
set -euo pipefail
cd "$(dirname "$0")/.."
SMODP=${1:-build/release/apps/smodp/smodp}
OUT=${OUT:-out/bimanual}
DATA=${DATA:-$OUT/data}
DEMOS=${DEMOS:-100}
STEPS=${STEPS:-20000}
STRETCH=${STRETCH:-0}
SEED=${SEED:-0}
THREADS=${THREADS:-2}
WORKERS=${WORKERS:-0}
LOAD_BALANCE=${LOAD_BALANCE:-context_and_chunks}
LAMBDA_LB=${LAMBDA_LB:-0.1}
EPISODES=${EPISODES:-10}
N_EXEC=${N_EXEC:-4}
TOKENS_PER_VIEW=${TOKENS_PER_VIEW:-0}
POOL_CELLS=${POOL_CELLS:-0}
PREDICTION=${PREDICTION:-epsilon}
PROPRIO_DROPOUT=${PROPRIO_DROPOUT:-0}
AUGMENT=${AUGMENT:-1}
X0_WEIGHT_CAP=${X0_WEIGHT_CAP:-1}
FIRST_SKILL_REPEAT=${FIRST_SKILL_REPEAT:-1}
INIT_FROM=${INIT_FROM:-}
[ -x "$SMODP" ] || { echo "bimanual: $SMODP is not an executable (pass the smodp binary)"; exit 2; }
mkdir -p "$OUT"
run=$OUT/train
source scripts/stretch_lib.sh

if [ ! -f "$DATA/annotations.json" ]; then
  log "collecting $DEMOS demonstrations per bimanual task"
  "$SMODP" sim collect --robot bimanual --demos "$DEMOS" --image-size 64 --workers "$WORKERS" \
    --out "$DATA"
fi

# aloha_edge with the load-balancing term chosen here (docs/model.md).
cfg=$OUT/aloha_edge_lb.json
/usr/bin/python3 - models/configs/aloha_edge.json "$cfg" "$LOAD_BALANCE" "$LAMBDA_LB" \
  "$TOKENS_PER_VIEW" "$POOL_CELLS" "$PREDICTION" <<'EOF'
import json, sys
src, dst, load_balance, lambda_lb, tokens_per_view, pool_cells, prediction = sys.argv[1:]
c = json.load(open(src))
c.update(name="aloha_edge_lb", load_balance=load_balance, lambda_lb=float(lambda_lb))
if int(tokens_per_view) > 0:
    c.update(tokens_per_view=int(tokens_per_view))
if int(pool_cells) > 0:
    c.update(pool_cells=int(pool_cells))
if prediction != "epsilon":
    c.update(prediction=prediction)
json.dump(c, open(dst, "w"), indent=2)
EOF

if [ "$(steps_done "$run")" -lt "$STEPS" ]; then
  log "training aloha_edge_lb ($(steps_done "$run") of $STEPS steps done)"
  extra=()
  [ "$AUGMENT" = 1 ] || extra=(--no-augment)
  [ -z "$INIT_FROM" ] || extra+=(--init-from "$INIT_FROM")
  "$SMODP" train "${extra[@]}" --config "$cfg" --data "$DATA" --annotations "$DATA/annotations.json" \
    --steps "$STEPS" --batch 32 --lr 3e-4 --seed "$SEED" --threads "$THREADS" \
    --save-every 500 --resume --time-limit "$STRETCH" --proprio-dropout "$PROPRIO_DROPOUT" \
    --x0-weight-cap "$X0_WEIGHT_CAP" --first-skill-repeat "$FIRST_SKILL_REPEAT" \
    --out "$run"
  if [ "$(steps_done "$run")" -lt "$STEPS" ]; then
    echo "bimanual: stopped at step $(steps_done "$run") of $STEPS; run the same command again"
    exit 75
  fi
fi

for q in experts none; do
  model=$OUT/bimanual_$q.smodp
  # A stage is redone when what it reads is newer (a run trained further, say).
  [ "$model" -nt "$run/model.safetensors" ] ||
    "$SMODP" convert "$run/model.safetensors" -o "$model" --quantize "$q" --n-exec "$N_EXEC" \
      --tasks "$run/tasks.json" --skills "$run/skills.json" >/dev/null
done

evaluate() {
  local name=$1 model=$2
  shift 2
  [ "$OUT/eval_$name.json" -nt "$model" ] && return 0
  log "evaluating $name ($EPISODES episodes per task)"
  "$SMODP" eval --robot bimanual --model "$model" --episodes "$EPISODES" "$@" \
    --json "$OUT/eval_$name.json" --contact-sheet "$OUT/sheet_$name.png" --quiet
}
evaluate int8 "$OUT/bimanual_experts.smodp"
evaluate fp32 "$OUT/bimanual_none.smodp" --fp32

if [ ! "$OUT/profile/profile.json" -nt "$OUT/bimanual_experts.smodp" ]; then
  log "profiling the routing on the demonstrations"
  "$SMODP" profile --model "$OUT/bimanual_experts.smodp" --data "$DATA" \
    --annotations "$DATA/annotations.json" --every 20 --out "$OUT/profile" >/dev/null
fi
"$SMODP" bench --model "$OUT/bimanual_experts.smodp" --json > "$OUT/bench.json"

/usr/bin/python3 - "$OUT" <<'EOF'
import json, os, sys
out = sys.argv[1]
for name in ("int8", "fp32"):
    e = json.load(open(os.path.join(out, f"eval_{name}.json")))
    per = ", ".join(f"{t['successes']}/{t['episodes']}" for t in e["tasks"])
    print(f"{name}: {100 * e['success_rate']:.1f} % ({e['successes']}/{e['episodes']}); "
          f"per task {per}")
print("bench:", open(os.path.join(out, "bench.json")).read().strip()[:400])
EOF
