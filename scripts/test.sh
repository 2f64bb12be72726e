#!/usr/bin/env bash
# Sets up the machine, builds everything once and runs every test suite (ctest), then checks
# the SDK as users get it:
#   1. the full build (Release, for the x86-64 baseline so its packages run on any amd64
#      robot) and its tests;
#   2. installed into a scratch prefix, the examples built and run against it; the Debian
#      packages built, unpacked, linked against, and the packaged tool run on a CPU without AVX;
#   3. the whole project built with AddressSanitizer and UBSan (clang; the same build holds the
#      fuzz targets) and its tests, but for the few left out in docs/reliability.md;
#   4. every parser fuzzed for a fixed number of executions (about 30 s each; libFuzzer, from
#      the committed seed corpora, after replaying the inputs of crashes found before);
#   5. the multi-threaded suites (thread pool, DDS node, C API, annotator) under
#      ThreadSanitizer;
#   6. the runtime and SDK library cross-built for aarch64, tests under qemu-aarch64, and the
#      arm64 packages linked by the C example run under qemu-aarch64.
# Each stage prints its time, and the end the total (docs/reliability.md has the figures).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
jobs=$(nproc)
scratch=$root/build/package_tests
supp=$root/tests/sanitizers
# Sanitizer builds at -O1 with line tables only: reports still name file and line, and the
# clang build of the whole project takes about half the time it takes at -O2 -g.
san_flags=(-DCMAKE_C_FLAGS_RELEASE="-O1 -gline-tables-only -DNDEBUG"
           -DCMAKE_CXX_FLAGS_RELEASE="-O1 -gline-tables-only -DNDEBUG")

stage_name=""
stage_start=$SECONDS
stage() {
  if [ -n "$stage_name" ]; then
    echo "== $stage_name: $((SECONDS - stage_start)) s"
  fi
  stage_name=$1
  stage_start=$SECONDS
  [ -n "$stage_name" ] && echo "== $stage_name"
  return 0
}

bash scripts/setup.sh

stage "[1/6] full build and tests"
cmake -S . -B build/ci -G Ninja -DCMAKE_BUILD_TYPE=Release -DSMODP_TRAINER_NATIVE=OFF
cmake --build build/ci -j"$jobs"
(cd build/ci && ctest --output-on-failure -j"$jobs")

stage "[2/6] installed SDK, examples and amd64 packages"
bash tests/package/install_test.sh build/ci "$scratch/install"
bash tests/package/deb_test.sh build/ci "$scratch/deb_amd64"

stage "[3/6] the whole project under AddressSanitizer and UBSan"
# Benchmarks are not built (no ctest suite runs them). Left out of ctest, with the reasons in
# docs/reliability.md: the end-to-end demo script, the tests that assert real-time rates, the
# PyTorch reference (Python only) and the allocation counters (they replace malloc, as ASan
# does).
cmake -S . -B build/asan -G Ninja -DCMAKE_BUILD_TYPE=Release "${san_flags[@]}" \
  -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ -DSMODP_FUZZ=ON -DSMODP_BUILD_BENCH=OFF \
  -DSMODP_TRAINER_NATIVE=OFF
cmake --build build/asan -j"$jobs"
(cd build/asan &&
  ASAN_OPTIONS=detect_leaks=1:abort_on_error=0 LSAN_OPTIONS=suppressions=$supp/lsan.supp \
  UBSAN_OPTIONS=print_stacktrace=1 \
  ctest --output-on-failure -j"$jobs" \
    -E '^(e2e_demo_quick|torch_.*|EvalViaDds\..*|Realtime\..*|(Profiler)?Alloc\..*|NodeTest\.Burst.*)$')

stage "[4/6] fuzzing every parser, a fixed number of executions each"
bash tests/fuzz/run.sh build/asan

stage "[5/6] multi-threaded suites under ThreadSanitizer"
# The tool without the trainer and the simulator: the node, the C API's model fixture and the
# annotator need neither, and compiling the trainer a third time would double this stage.
cmake -S . -B build/tsan -G Ninja -DCMAKE_BUILD_TYPE=Release "${san_flags[@]}" \
  -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ -DSMODP_SANITIZE=thread -DSMODP_BUILD_TRAINER=OFF \
  -DSMODP_BUILD_SIM=OFF -DSMODP_BUILD_BENCH=OFF
cmake --build build/tsan -j"$jobs" --target smodp runtime_policy_test runtime_thread_pool_test smodp_dds_node_test \
  smodp_dds_limits_test smodp_capi_test smodp_capi_exec_test annotate_server_test
(cd build/tsan &&
  TSAN_OPTIONS="halt_on_error=1 second_deadlock_stack=1 suppressions=$supp/tsan.supp" \
  ctest --output-on-failure -j"$jobs" \
    -R '^((Policy|ThreadPool|NodeTest|NodeLimits|AnnotateServer)\..*|smodp_capi_(model|test|exec_test))$' \
    -E '^NodeTest\.Burst.*$')

stage "[6/6] aarch64 cross build, tests and packages under qemu-aarch64"
cmake -S . -B build/aarch64 -G Ninja -DCMAKE_BUILD_TYPE=Release -DSMODP_RUNTIME_ONLY=ON \
  -DCMAKE_TOOLCHAIN_FILE="$root/targets/aarch64/toolchain.cmake"
cmake --build build/aarch64 -j"$jobs"
(cd build/aarch64 && ctest --output-on-failure -j"$jobs")
bash tests/package/deb_test.sh build/aarch64 "$scratch/deb_arm64"
stage ""
echo "== all stages passed in $SECONDS s"
