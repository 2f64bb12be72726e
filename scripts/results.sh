#!/usr/bin/env bash
# The comparisons of docs/results.md on the simulated robot, on one dataset and one budget:
#   multi: SMoDP (skill routing) vs noise routing vs dense, and SMoDP without InterCL, without
#          IntraCL and without both; the full model also evaluated in float32;
#   ood:   transfer with 1, 5 and 10 demonstrations per task: frozen experts (skill predictor
#          and routers trained from the multi SMoDP model), full fine-tuning from it, and from
#          scratch, all with the same steps.
# Every model is converted with int8 experts and evaluated closed loop. Results go to
# OUT/results.json and a Markdown table (success with its 95 % Wilson interval) on stdout.
#
# Long budgets train in stretches: with STRETCH=SEC each training call stops after SEC seconds
# with a checkpoint, and the script exits with status 75; running the same command again
# resumes where it stopped (finished runs and evaluations are never redone). A chain:
#   until STRETCH=3600 CONFIG=edge ... scripts/results.sh; [ $? -ne 75 ]; do :; done
#
# Usage: scripts/results.sh [SMODP_BINARY]
# Environment: CONFIG (tiny), STEPS (6000), OOD_STEPS (1500), DEMOS (20), EPISODES (10),
#              OUT (out/results), DATA (a multi dataset to reuse; collected if absent),
#              TASKS (multi task indices of a sub-suite, e.g. "0 5 10 15"; default all),
#              STRETCH (seconds per training call; 0 = train to the end), SEED (0),
#              THREADS (2), N_EXEC (actions executed per chunk; default the model's),
#              SKIP_OOD (1 = multi comparisons only), VARIANTS (the multi variants to run, in
#              order; default "smodp noise dense no_inter no_intra no_cl", "" for none;
#              also inter_small, InterCL's weight at 0.01, and inter_small_lb, the same with
#              the chunk rows balanced on their own; transfer needs smodp, or BASE),
#              BASE (a float checkpoint of a multi model to transfer from instead of the smodp
#              run, e.g. the shipped model exported with `smodp convert MODEL.smodp -o
#              BASE.safetensors`; its skill table is BASE's stem + .skills.json, or skills.json
#              beside it), BASE_CONFIG (the config the ood runs train with; default the smodp
#              variant's). The ood rows: zero-shot (BASE with the ood task table, no training),
#              then frozen experts, full fine-tuning and from scratch at 1, 5, 10 demos per task.
set -euo pipefail
cd "$(dirname "$0")/.."
SMODP=${1:-build/release/apps/smodp/smodp}
CONFIG=${CONFIG:-tiny}
STEPS=${STEPS:-6000}
OOD_STEPS=${OOD_STEPS:-1500}
DEMOS=${DEMOS:-20}
EPISODES=${EPISODES:-10}
OUT=${OUT:-out/results}
DATA=${DATA:-$OUT/data_multi}
TASKS=${TASKS:-}
STRETCH=${STRETCH:-0}
SEED=${SEED:-0}
THREADS=${THREADS:-2}
N_EXEC=${N_EXEC:-}
SKIP_OOD=${SKIP_OOD:-0}
VARIANTS=${VARIANTS-smodp noise dense no_inter no_intra no_cl}
BASE=${BASE:-}
BASE_CONFIG=${BASE_CONFIG:-}
mkdir -p "$OUT"
[ -x "$SMODP" ] || { echo "results: $SMODP is not an executable (pass the smodp binary)"; exit 2; }

source scripts/stretch_lib.sh
unfinished=0

if [ -n "$VARIANTS" ] && [ ! -f "$DATA/annotations.json" ]; then
  log "collecting multi ($DEMOS demos per task)"
  "$SMODP" sim collect --suite multi --demos "$DEMOS" --image-size 64 --out "$DATA"
fi

# A sub-suite trains on the chosen tasks' files only (links, with their annotations) and is
# evaluated on the same tasks: the model's task table holds their names, so eval finds them.
task_args=()
if [ -n "$TASKS" ]; then
  sub=$OUT/data_multi_tasks
  "$SMODP" sim tasks --suite multi > "$OUT/multi_tasks.txt"
  /usr/bin/python3 - "$DATA" "$sub" "$OUT/multi_tasks.txt" $TASKS <<'EOF'
import json, os, re, sys
data, sub, listing, *tasks = sys.argv[1:]
# eval --tasks counts the whole suite (sim tasks' numbering); DATA's tasks.json holds the
# tasks it was collected with (all of them, or those of sim collect --tasks), by instruction.
index = {}
for line in open(listing):
    m = re.match(r"^\s*(\d+)  (\S.*)$", line)
    if m:
        index[int(m.group(1))] = m.group(2).strip()
by_instruction = {t["instruction"]: t["name"]
                  for t in json.load(open(os.path.join(data, "tasks.json")))}
wanted = []
for t in tasks:
    if int(t) not in index or index[int(t)] not in by_instruction:
        sys.exit(f"results: multi task {t} is not in {data}/tasks.json")
    wanted.append(by_instruction[index[int(t)]])
os.makedirs(sub, exist_ok=True)
ann = json.load(open(os.path.join(data, "annotations.json")))
keep = {}
for name in wanted:
    f = f"{name}_demo.hdf5"
    src = os.path.abspath(os.path.join(data, f))
    if not os.path.exists(src):
        sys.exit(f"results: {src} is missing from DATA")
    dst = os.path.join(sub, f)
    if not os.path.lexists(dst):
        os.symlink(src, dst)
    keep.update({k: v for k, v in ann.items() if k.startswith(f"{name}_demo/")})
json.dump(keep, open(os.path.join(sub, "annotations.json"), "w"))
print(f"results: sub-suite of {len(wanted)} tasks, {len(keep)} demos: {', '.join(wanted)}")
EOF
  DATA=$sub
  # shellcheck disable=SC2206
  task_args=(--tasks $TASKS)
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

# train NAME CONFIG_FILE DATA STEPS [extra train args...]: trains (or resumes: a resumed run
# ignores --init-from) for at most STRETCH seconds, then converts once the run has all its
# steps. Returns 1 if unfinished.
train() {
  local name=$1 cfg=$2 data=$3 steps=$4
  shift 4
  local run=$OUT/$name
  if [ -f "$run/policy.smodp" ]; then return 0; fi
  if [ "$(steps_done "$run")" -lt "$steps" ]; then
    log "training $name ($(steps_done "$run") of $steps steps done)"
    "$SMODP" train --config "$cfg" --data "$data" --annotations "$data/annotations.json" \
      --steps "$steps" --batch 32 --lr 3e-4 --seed "$SEED" --threads "$THREADS" \
      --save-every 250 --resume --time-limit "$STRETCH" --out "$run" "$@" 2>&1 |
      tee -a "$run.train.log" | grep -E "trainable|steps in|time limit|^\[#{24}\]" || true
  fi
  if [ "$(steps_done "$run")" -lt "$steps" ]; then
    echo "results: $name stopped at step $(steps_done "$run") of $steps (STRETCH=$STRETCH)"
    unfinished=1
    return 1
  fi
  convert "$name" experts "$run/policy.smodp"
}

# convert NAME QUANTIZE OUT: the run's model with its tables (and N_EXEC, if set).
convert() {
  local run=$OUT/$1 nx=()
  [ -n "$N_EXEC" ] && nx=(--n-exec "$N_EXEC")
  "$SMODP" convert "$run/model.safetensors" -o "$3" --quantize "$2" "${nx[@]}" \
    --tasks "$run/tasks.json" --skills "$run/skills.json" >/dev/null
}

# evaluate NAME SUITE [fp32]: closed loop with int8 experts (or the float32 conversion).
evaluate() {
  local name=$1 suite=$2 precision=${3:-int8}
  local run=$OUT/$name model=$OUT/$name/policy.smodp json=$OUT/$name/eval_$suite.json
  local flags=()
  [ -f "$model" ] || return 0
  [ "$suite" = multi ] && flags=("${task_args[@]}")
  if [ "$precision" = fp32 ]; then
    model=$run/policy_fp32.smodp
    json=$run/eval_${suite}_fp32.json
    flags+=(--fp32)
    [ -f "$model" ] || convert "$name" none "$model"
  fi
  if [ -f "$json" ]; then return 0; fi
  log "evaluating $name on $suite, $precision ($EPISODES episodes per task)"
  "$SMODP" eval --model "$model" --suite "$suite" --episodes "$EPISODES" "${flags[@]}" \
    --json "$json" --quiet
}

derive smodp
derive noise 'routing="noise"'
derive dense 'routing="dense"'
derive no_inter 'lambda_inter=0'
derive no_intra 'lambda_intra=0'
derive no_cl 'lambda_inter=0' 'lambda_intra=0'
# InterCL at a tenth of its weight: its gradient on the shared encoder then sits below the
# diffusion loss's instead of several times above it (docs/results.md).
derive inter_small 'lambda_inter=0.01'
# The same with the chunk rows balanced on their own (docs/model.md §10), against collapse.
derive inter_small_lb 'lambda_inter=0.01' 'load_balance="context_and_chunks"' 'lambda_lb=0.1'
for v in $VARIANTS; do
  [ -f "$OUT/$v.json" ] || { echo "results: unknown variant '$v' in VARIANTS"; exit 2; }
  if train "$v" "$OUT/$v.json" "$DATA" "$STEPS"; then
    evaluate "$v" multi
    [ "$v" = smodp ] && evaluate "$v" multi fp32
  fi
done

# The base of the transfer runs: BASE, or the smodp run once it is trained.
base_ckpt=$BASE base_skills=
if [ -n "$BASE" ]; then
  [ -f "$BASE" ] || { echo "results: BASE $BASE is not a file"; exit 2; }
  base_skills=${BASE%.safetensors}.skills.json
  [ -f "$base_skills" ] || base_skills=$(dirname "$BASE")/skills.json
  [ -f "$base_skills" ] || { echo "results: no skill table beside BASE ($base_skills)"; exit 2; }
elif [ -f "$OUT/smodp/policy.smodp" ]; then
  base_ckpt=$OUT/smodp/model.safetensors base_skills=$OUT/smodp/skills.json
fi
ood_cfg=${BASE_CONFIG:-$OUT/smodp.json}

# Zero-shot: the base model itself with the ood task table, no ood data.
zero_shot() {
  local run=$OUT/ood_zeroshot
  mkdir -p "$run"
  if [ ! -f "$run/policy.smodp" ]; then
    local nx=()
    [ -n "$N_EXEC" ] && nx=(--n-exec "$N_EXEC")
    "$SMODP" convert "$base_ckpt" -o "$run/policy.smodp" --quantize experts "${nx[@]}" \
      --tasks "$1/tasks.json" --skills "$base_skills" >/dev/null
  fi
  evaluate ood_zeroshot ood
}

if [ "$SKIP_OOD" != 1 ] && [ -n "$base_ckpt" ]; then
  for n in 1 5 10; do
    d=$OUT/data_ood_$n
    if [ ! -f "$d/annotations.json" ]; then
      log "collecting ood ($n demos per task)"
      "$SMODP" sim collect --suite ood --demos "$n" --image-size 64 --out "$d" --seed 17 --quiet
    fi
    [ "$n" = 10 ] && zero_shot "$d"
    base=(--init-from "$base_ckpt")
    train "ood${n}_frozen" "$ood_cfg" "$d" "$OOD_STEPS" "${base[@]}" --freeze experts &&
      evaluate "ood${n}_frozen" ood
    train "ood${n}_finetune" "$ood_cfg" "$d" "$OOD_STEPS" "${base[@]}" &&
      evaluate "ood${n}_finetune" ood
    train "ood${n}_scratch" "$ood_cfg" "$d" "$OOD_STEPS" && evaluate "ood${n}_scratch" ood
  done
fi

/usr/bin/python3 - "$OUT" <<'EOF'
import glob, json, math, os, re, sys
out = sys.argv[1]

def wilson(k, n, z=1.96):
    if n == 0:
        return 0.0, 0.0
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)

rows = {}
# Every run with a training log or an evaluation (the zero-shot row trains nothing).
names = {os.path.basename(p)[: -len(".train.log")]
         for p in glob.glob(os.path.join(out, "*.train.log"))}
names |= {os.path.basename(os.path.dirname(p))
          for p in glob.glob(os.path.join(out, "*", "eval_*.json"))}
for name in sorted(names):
    log = os.path.join(out, name + ".train.log")
    text = open(log, errors="replace").read() if os.path.exists(log) else ""
    m = re.search(r"(\d+) trainable of (\d+) parameters", text)
    r = {"trainable": int(m.group(1)), "parameters": int(m.group(2))} if m else {}
    if name == "ood_zeroshot":
        r["trainable"] = 0
    for key, f in (("multi", "eval_multi.json"), ("multi fp32", "eval_multi_fp32.json"),
                   ("ood", "eval_ood.json")):
        p = os.path.join(out, name, f)
        if os.path.exists(p):
            e = json.load(open(p))
            k, n = e["successes"], e["episodes"]
            lo, hi = wilson(k, n)
            r[key] = {"success_rate": e["success_rate"], "successes": k, "episodes": n,
                      "wilson95": [lo, hi]}
    rows[name] = r
json.dump(rows, open(os.path.join(out, "results.json"), "w"), indent=2)
print("| run | trainable parameters | suite | success | 95 % interval |")
print("|---|---|---|---|---|")
for name, r in rows.items():
    for key in ("multi", "multi fp32", "ood"):
        if key in r:
            s = r[key]
            print(f"| {name} | {r.get('trainable', '?')} | {key} | "
                  f"{100 * s['success_rate']:.1f} % ({s['successes']}/{s['episodes']}) | "
                  f"{100 * s['wilson95'][0]:.1f}-{100 * s['wilson95'][1]:.1f} % |")
EOF
if [ "$unfinished" = 1 ]; then
  echo "results: some runs are unfinished; run the same command again to continue"
  exit 75
fi
