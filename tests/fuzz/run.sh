#!/usr/bin/env bash
# Runs every fuzz target of a -DSMODP_FUZZ=ON build for a fixed number of executions from its
# committed seed corpus (tests/fuzz/corpus/<target>), after replaying the inputs of crashes found
# and fixed (tests/fuzz/regressions/<target>). With the fixed seed and count every CI pass does
# the same work and explores nearly the same inputs (measured: the corpora end a few inputs
# apart between runs); the counts are about 30 s
# of each target on the 2-core CI machine (docs/reliability.md). A wall-time cap per target is
# only a safety net for a much slower machine: a run it stops is reported, not failed. Prints
# executions and corpus size per target; exits non-zero on the first crash, leak, UBSan finding
# or timeout, leaving the input in <build>/fuzz_work/<target>/ (crash-*, leak-*, timeout-*).
#   tests/fuzz/run.sh BUILD_DIR [RUNS_SCALE] [CAP_SECONDS_PER_TARGET]
# RUNS_SCALE multiplies every count (e.g. 10 for a longer local session); default 1, cap 120 s.
set -euo pipefail
build=$(cd "$1" && pwd)
scale=${2:-1}
cap=${3:-120}
here=$(cd "$(dirname "$0")" && pwd)
targets=(fuzz_loader fuzz_safetensors fuzz_config fuzz_annotations fuzz_answer fuzz_node_checks
         fuzz_hdf5_demos)
# Executions per target: about 30 s each here.
declare -A runs=([fuzz_loader]=200000 [fuzz_safetensors]=350000 [fuzz_config]=400000
                 [fuzz_annotations]=400000 [fuzz_answer]=250000 [fuzz_node_checks]=400000
                 [fuzz_hdf5_demos]=2100)
for t in "${targets[@]}"; do
  bin=$build/tests/fuzz/$t
  [ -x "$bin" ] || { echo "fuzz: $bin is missing (configure with -DSMODP_FUZZ=ON)"; exit 1; }
  work=$build/fuzz_work/$t
  rm -rf "$work" && mkdir -p "$work/corpus"
  if [ "$t" = fuzz_loader ]; then
    "$build/tests/fuzz/fuzz_seed" "$work/corpus" > /dev/null  # valid tiny models
    max_len=600000
  else
    cp "$here/corpus/$t"/* "$work/corpus/"
    max_len=65536
  fi
  if [ -d "$here/regressions/$t" ]; then
    "$bin" -runs=0 "$here/regressions/$t"/* > "$work/regressions.log" 2>&1 ||
      { cat "$work/regressions.log"; echo "fuzz: $t fails a regression input"; exit 1; }
  fi
  n=$((runs[$t] * scale))
  start=$SECONDS
  (cd "$work" && TMPDIR=$work "$bin" corpus -seed=1 -runs="$n" -max_total_time="$cap" \
     -max_len=$max_len -timeout=10 -rss_limit_mb=3072 -print_final_stats=1 > run.log 2>&1) ||
    { tail -n 60 "$work/run.log"; echo "fuzz: $t found a crash (input in $work)"; exit 1; }
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$work/run.log")
  note=""
  [ "$execs" -lt "$n" ] && note=" (stopped by the ${cap} s cap: not the reproducible run)"
  echo "fuzz: $t ok, $execs of $n executions in $((SECONDS - start)) s, corpus" \
       "$(ls "$work/corpus" | wc -l) inputs$note"
done
