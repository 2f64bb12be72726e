#!/usr/bin/env bash
# Runs `smodp demo --quick` (from the shipped model) and `smodp demo --from-scratch --quick`,
# and checks what they leave behind.
set -euo pipefail
smodp=$1
out=$2
root=$3
rm -rf "$out" "$out.scratch"
cd "$root"   # where a newcomer runs the demo: the shipped model is found from here

# --- the default demo: shipped model, transfer, profile
"$smodp" demo --quick --out "$out" > "$out.stdout" 2> "$out.stderr" ||
  { cat "$out.stdout" "$out.stderr"; exit 1; }
for f in summary.json eval_multi_int8.json eval_multi_fp32.json contact_sheet_multi.png \
         contact_sheet_ood.png shipped/shipped.safetensors transfer/transfer_int8.smodp \
         transfer/zero_shot_int8.smodp transfer/eval_transfer.json transfer/eval_zero_shot.json \
         transfer/train/losses.csv profile/profile.json profile/expert_activation_by_skill.png \
         profile/expert_latency.png; do
  [ -s "$out/$f" ] || { echo "missing $out/$f"; exit 1; }
done
for s in "== summary" "transfer gain over zero-shot" "LIBERO-90 96.9 %" "LIBERO-10 52.0 %"; do
  grep -q -- "$s" "$out.stdout" || { echo "summary lacks '$s'"; exit 1; }
done
"$smodp" verify "$out/transfer/transfer_int8.smodp"
# The transfer trained the skill predictor and routers only: every expert tensor of the
# transferred model holds the shipped model's values, and something else changed.
crcs() {
  "$smodp" inspect --json --tensors "$1" |
    python3 -c 'import json,sys; [print(t["module"], t["name"], t["data_crc32c"]) for t in json.load(sys.stdin)["tensors"]]'
}
crcs targets/sim/policies/edge_multi.smodp > "$out.shipped.crc"
crcs "$out/transfer/transfer_int8.smodp" > "$out.transfer.crc"
diff <(grep '^experts ' "$out.shipped.crc") <(grep '^experts ' "$out.transfer.crc") ||
  { echo "the transfer changed expert weights"; exit 1; }
[ "$(grep -c '^experts ' "$out.shipped.crc")" -gt 0 ] || { echo "no expert tensors listed"; exit 1; }
! diff -q "$out.shipped.crc" "$out.transfer.crc" > /dev/null || { echo "the transfer changed nothing"; exit 1; }
# A second run reuses the collected data and the trained model, and says so.
"$smodp" demo --quick --out "$out" > "$out.stdout2" 2> /dev/null
[ "$(grep -c 'reusing' "$out.stdout2")" -eq 2 ] || { echo "rerun did not reuse"; exit 1; }

# --- the from-scratch pipeline
o=$out.scratch
"$smodp" demo --from-scratch --quick --out "$o" 2>"$o.stderr" || { cat "$o.stderr"; exit 1; }
# Into a file, progress comes as whole lines (about one per 5 % of the work), not redraws.
if grep -q $'\r' "$o.stderr"; then echo "progress redraws in a log"; exit 1; fi
[ "$(grep -c '^sim collect' "$o.stderr")" -le 21 ] || { echo "progress lines"; exit 1; }
[ "$(grep -c '^eval multi' "$o.stderr")" -le 42 ] || { echo "eval progress lines"; exit 1; }
for f in summary.json eval_fp32.json eval_int8.json policy_fp32.smodp policy_int8.smodp \
         contact_sheet.png train/losses.csv train/loss_curve.png data/annotations.json; do
  [ -s "$o/$f" ] || { echo "missing $o/$f"; exit 1; }
done
"$smodp" verify "$o/policy_int8.smodp"
# success_rate is the first key of the evaluation JSON, as users parse it.
head -c 40 "$o/eval_int8.json" | grep -q '"success_rate"' || { echo "eval JSON layout"; exit 1; }
# The same policy from one of the demonstrations' own initial states, as a user checks
# memorisation; the JSON says which states ran.
"$smodp" eval --model "$o/policy_int8.smodp" --training-states --episodes 1 --tasks 0 \
  --workers 1 --quiet --json "$o/eval_training_states.json"
grep -q '"initial_states": "training"' "$o/eval_training_states.json" ||
  { echo "eval --training-states"; exit 1; }
grep -q '"initial_states": "evaluation"' "$o/eval_int8.json" || { echo "eval states"; exit 1; }
grep -q '"conditioning": "instruction"' "$o/eval_int8.json" || { echo "eval conditioning"; exit 1; }
# A two-goal `long` task, goal by goal, with a model trained on one-goal tasks.
"$smodp" eval --model "$o/policy_int8.smodp" --suite long --goal-by-goal --episodes 1 --tasks 0 \
  --workers 1 --quiet --json "$o/eval_long_goals.json"
grep -q '"conditioning": "goal_by_goal"' "$o/eval_long_goals.json" ||
  { echo "eval --goal-by-goal"; exit 1; }
# Options of the from-scratch pipeline need --from-scratch.
if "$smodp" demo --steps 10 --out "$o.bad" > /dev/null 2>&1; then
  echo "--steps without --from-scratch was accepted"; exit 1
fi
# A collect into a directory whose parents do not exist yet creates them.
rm -rf "$out.nested"
"$smodp" sim collect --suite multi --tasks 0 --demos 1 --out "$out.nested/a/b" 2>/dev/null
[ -s "$out.nested/a/b/annotations.json" ] || { echo "collect into a new nested directory"; exit 1; }
rm -rf "$out.nested"
echo "1 passed, 0 failed"
