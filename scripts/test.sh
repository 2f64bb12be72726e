#!/usr/bin/env bash
# Sets up the machine, builds everything once and runs every test suite (ctest), then checks
# the SDK as users get it:
#   1. the full build (Release, for the x86-64 baseline so its packages run on any amd64
#      robot) and its tests;
#   2. installed into a scratch prefix, the examples built and run against it; the Debian
#      packages built, unpacked, linked against, and the packaged tool run on a CPU without AVX;
#   3. the loader's corrupt-file tests again under AddressSanitizer (runtime-only build);
#   4. every parser fuzzed for 30 s (libFuzzer with ASan and UBSan, clang) from the committed
#      seed corpora, after replaying the inputs of crashes found before (docs/reliability.md);
#   5. the runtime and SDK library cross-built for aarch64, tests under qemu-aarch64, and the
#      arm64 packages linked by the C example run under qemu-aarch64.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
jobs=$(nproc)
scratch=$root/build/package_tests

bash scripts/setup.sh

echo "== [1/5] full build and tests"
cmake -S . -B build/ci -G Ninja -DCMAKE_BUILD_TYPE=Release -DSMODP_TRAINER_NATIVE=OFF
cmake --build build/ci -j"$jobs"
(cd build/ci && ctest --output-on-failure -j"$jobs")

echo "== [2/5] installed SDK, examples and amd64 packages"
bash tests/package/install_test.sh build/ci "$scratch/install"
bash tests/package/deb_test.sh build/ci "$scratch/deb_amd64"

echo "== [3/5] runtime tests under AddressSanitizer"
cmake -S . -B build/asan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DSMODP_RUNTIME_ONLY=ON \
  -DSMODP_ASAN=ON
cmake --build build/asan -j"$jobs"
(cd build/asan && ctest --output-on-failure -j"$jobs")

echo "== [4/5] fuzzing every parser, 30 s each"
# No simulator, DDS or benchmarks: the fuzz targets compile the node's checks from its sources.
cmake -S . -B build/fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_C_COMPILER=clang \
  -DCMAKE_CXX_COMPILER=clang++ -DSMODP_FUZZ=ON -DSMODP_BUILD_SIM=OFF -DSMODP_WITH_DDS=OFF \
  -DSMODP_BUILD_BENCH=OFF -DSMODP_TRAINER_NATIVE=OFF
cmake --build build/fuzz -j"$jobs" --target fuzz_seed fuzz_loader fuzz_safetensors fuzz_config \
  fuzz_annotations fuzz_answer fuzz_node_checks fuzz_hdf5_demos
bash tests/fuzz/run.sh build/fuzz 30

echo "== [5/5] aarch64 cross build, tests and packages under qemu-aarch64"
cmake -S . -B build/aarch64 -G Ninja -DCMAKE_BUILD_TYPE=Release -DSMODP_RUNTIME_ONLY=ON \
  -DCMAKE_TOOLCHAIN_FILE="$root/targets/aarch64/toolchain.cmake"
cmake --build build/aarch64 -j"$jobs"
(cd build/aarch64 && ctest --output-on-failure -j"$jobs")
bash tests/package/deb_test.sh build/aarch64 "$scratch/deb_arm64"
