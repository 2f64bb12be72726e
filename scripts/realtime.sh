#!/usr/bin/env bash
# Real-time chunk execution on the simulated robot (docs/dds.md, "Measured: real time"): the
# shipped edge model in a node with an added inference delay, the robot's 20 Hz controller
# executing its chunks through the SDK's scheduler with each merge policy, against lockstep.
# Writes OUT/<cell>.json and a Markdown table on stdout.
#
# Usage: scripts/realtime.sh [SMODP_BINARY]
# Environment: TASKS ("0 4 8 12 16"), EPISODES (2), DELAYS ("0 50 150"),
#              MERGES ("replace temporal_ensemble blend"), RATE (20), DOMAIN (43),
#              OUT (out/realtime), MODEL (targets/sim/policies/edge_multi.smodp).
set -euo pipefail
cd "$(dirname "$0")/.."
SMODP=${1:-build/release/apps/smodp/smodp}
TASKS=${TASKS:-0 4 8 12 16}
EPISODES=${EPISODES:-2}
DELAYS=${DELAYS:-0 50 150}
MERGES=${MERGES:-replace temporal_ensemble blend}
RATE=${RATE:-20}
DOMAIN=${DOMAIN:-43}
OUT=${OUT:-out/realtime}
MODEL=${MODEL:-targets/sim/policies/edge_multi.smodp}
export CYCLONEDDS_URI=file://$PWD/sdk/config/cyclonedds.xml
mkdir -p "$OUT"
NODE=
stop_node() { if [ -n "$NODE" ]; then kill -INT "$NODE"; wait "$NODE" || true; NODE=; fi; }
trap stop_node EXIT
eval_cell() {  # eval_cell NAME ARGS...
  local name=$1
  shift
  # shellcheck disable=SC2086
  "$SMODP" eval --via-dds --model "$MODEL" --suite multi --tasks $TASKS --episodes "$EPISODES" \
    --domain "$DOMAIN" --quiet --json "$OUT/$name.json" "$@" > "$OUT/$name.txt"
}
for delay in $DELAYS; do
  "$SMODP" node --model "$MODEL" --domain "$DOMAIN" --added-delay-ms "$delay" \
    2> "$OUT/node_$delay.log" &
  NODE=$!
  # Lockstep waits for every chunk, so its episodes do not depend on the delay: once.
  if [ "$delay" = "$(echo "$DELAYS" | awk '{print $1}')" ]; then eval_cell lockstep; fi
  for merge in $MERGES; do eval_cell "${merge}_$delay" --rate "$RATE" --merge "$merge"; done
  stop_node
done
echo "| execution | delay ms | success | episodes | mean sq. jerk (m^2/s^6) | steps without action | stale chunks | median round trip ms |"
echo "|---|---|---|---|---|---|---|---|"
for f in "$OUT"/lockstep.json "$OUT"/*_*.json; do
  [ -f "$f" ] || continue
  name=$(basename "$f" .json)
  jq -r --arg n "$name" '"| \(if .execution == "lockstep" then "lockstep" else .merge end) | \(if .execution == "lockstep" then "any" else ($n | split("_") | last) end) | \(.success_rate * 100 | round) % | \(.episodes) | \(.mean_sq_jerk | round) | \(.no_action_steps) of \(.steps) | \(.stale_chunks) | \(.round_trip_ms_median * 100 | round / 100) |"' "$f"
done
