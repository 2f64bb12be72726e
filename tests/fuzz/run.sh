#!/usr/bin/env bash
# Runs every fuzz target of a -DSMODP_FUZZ=ON build for a bounded time from its committed seed
# corpus (tests/fuzz/corpus/<target>), after replaying the inputs of crashes found and fixed
# (tests/fuzz/regressions/<target>). Prints executions and corpus size per target; exits
# non-zero on the first crash, leak, UBSan finding or timeout, leaving the input in
# <build>/fuzz_work/<target>/ (crash-*, leak-*, timeout-*).
#   tests/fuzz/run.sh BUILD_DIR [SECONDS_PER_TARGET]
set -euo pipefail
build=$(cd "$1" && pwd)
seconds=${2:-30}
here=$(cd "$(dirname "$0")" && pwd)
targets=(fuzz_loader fuzz_safetensors fuzz_config fuzz_annotations fuzz_answer fuzz_node_checks
         fuzz_hdf5_demos)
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
  # A fixed seed: each CI run explores the same way first, so a pass is reproducible.
  (cd "$work" && TMPDIR=$work "$bin" corpus -seed=1 -max_total_time="$seconds" -max_len=$max_len \
     -timeout=10 -rss_limit_mb=3072 -print_final_stats=1 > run.log 2>&1) ||
    { tail -n 60 "$work/run.log"; echo "fuzz: $t found a crash (input in $work)"; exit 1; }
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$work/run.log")
  echo "fuzz: $t ok, $execs executions in ${seconds} s, corpus $(ls "$work/corpus" | wc -l) inputs"
done
