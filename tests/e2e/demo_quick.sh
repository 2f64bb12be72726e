#!/usr/bin/env bash
# Runs `smodp demo --quick` and checks what it leaves behind.
set -euo pipefail
smodp=$1
out=$2
rm -rf "$out"
"$smodp" demo --quick --out "$out" 2>"$out.stderr" || { cat "$out.stderr"; exit 1; }
# Into a file, progress comes as whole lines (about one per 5 % of the work), not redraws.
if grep -q $'\r' "$out.stderr"; then echo "progress redraws in a log"; exit 1; fi
[ "$(grep -c '^sim collect' "$out.stderr")" -le 21 ] || { echo "progress lines"; exit 1; }
[ "$(grep -c '^eval multi' "$out.stderr")" -le 42 ] || { echo "eval progress lines"; exit 1; }
for f in summary.json eval_fp32.json eval_int8.json policy_fp32.smodp policy_int8.smodp \
         contact_sheet.png train/losses.csv train/loss_curve.png data/annotations.json; do
  [ -s "$out/$f" ] || { echo "missing $out/$f"; exit 1; }
done
"$smodp" verify "$out/policy_int8.smodp"
# success_rate is the first key of the evaluation JSON, as users parse it.
head -c 40 "$out/eval_int8.json" | grep -q '"success_rate"' || { echo "eval JSON layout"; exit 1; }
# The same policy from one of the demonstrations' own initial states, as a user checks
# memorisation; the JSON says which states ran.
"$smodp" eval --model "$out/policy_int8.smodp" --training-states --episodes 1 --tasks 0 \
  --workers 1 --quiet --json "$out/eval_training_states.json"
grep -q '"initial_states": "training"' "$out/eval_training_states.json" ||
  { echo "eval --training-states"; exit 1; }
grep -q '"initial_states": "evaluation"' "$out/eval_int8.json" || { echo "eval states"; exit 1; }
# A collect into a directory whose parents do not exist yet creates them.
rm -rf "$out.nested"
"$smodp" sim collect --suite multi --tasks 0 --demos 1 --out "$out.nested/a/b" 2>/dev/null
[ -s "$out.nested/a/b/annotations.json" ] || { echo "collect into a new nested directory"; exit 1; }
rm -rf "$out.nested"
echo "1 passed, 0 failed"
