#!/usr/bin/env bash
# Runs `smodp demo --quick` and checks what it leaves behind.
set -euo pipefail
smodp=$1
out=$2
rm -rf "$out"
"$smodp" demo --quick --out "$out"
for f in summary.json eval_fp32.json eval_int8.json policy_fp32.smodp policy_int8.smodp \
         contact_sheet.png train/losses.csv train/loss_curve.png data/annotations.json; do
  [ -s "$out/$f" ] || { echo "missing $out/$f"; exit 1; }
done
"$smodp" verify "$out/policy_int8.smodp"
# success_rate is the first key of the evaluation JSON, as users parse it.
head -c 40 "$out/eval_int8.json" | grep -q '"success_rate"' || { echo "eval JSON layout"; exit 1; }
echo "1 passed, 0 failed"
