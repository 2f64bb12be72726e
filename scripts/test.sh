#!/usr/bin/env bash
# Sets up the machine, builds everything once and runs every test suite (ctest).
#   1. the full build (Release) and its tests;
#   2. the loader's corrupt-file tests again under AddressSanitizer (runtime-only build);
#   3. the runtime cross-built for aarch64, its tests run under qemu-aarch64.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
jobs=$(nproc)

bash scripts/setup.sh

echo "== [1/3] full build and tests"
cmake -S . -B build/ci -G Ninja -DCMAKE_BUILD_TYPE=Release
cmake --build build/ci -j"$jobs"
(cd build/ci && ctest --output-on-failure -j"$jobs")

echo "== [2/3] runtime tests under AddressSanitizer"
cmake -S . -B build/asan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DSMODP_RUNTIME_ONLY=ON \
  -DSMODP_ASAN=ON
cmake --build build/asan -j"$jobs"
(cd build/asan && ctest --output-on-failure -j"$jobs")

echo "== [3/3] aarch64 cross build, tests under qemu-aarch64"
cmake -S . -B build/aarch64 -G Ninja -DCMAKE_BUILD_TYPE=Release -DSMODP_RUNTIME_ONLY=ON \
  -DCMAKE_TOOLCHAIN_FILE="$root/targets/aarch64/toolchain.cmake"
cmake --build build/aarch64 -j"$jobs"
(cd build/aarch64 && ctest --output-on-failure -j"$jobs")
