# Helpers of the scripts that train in stretches (results.sh, bimanual.sh); sourced, not run.

log() { printf '\n== %s\n' "$*"; }

# steps_done RUN: the last step RUN/losses.csv records (0 before the first).
steps_done() {
  local csv=$1/losses.csv
  [ -f "$csv" ] || { echo 0; return; }
  tail -n 1 "$csv" | cut -d, -f1 | grep -E '^[0-9]+$' || echo 0
}
