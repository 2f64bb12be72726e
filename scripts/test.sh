#!/usr/bin/env bash
# Sets up the machine, builds everything once and runs every test suite (ctest), then checks
# the SDK as users get it:
#   1. the full build (Release, for the x86-64 baseline so its packages run on any amd64
#      robot) and its tests;
#   2. installed into a scratch prefix, the examples built and run against it; the Debian
#      packages built, unpacked, linked against, and the packaged tool run on a CPU without AVX;
#   3. the loader's corrupt-file tests again under AddressSanitizer (runtime-only build);
#   4. the runtime and SDK library cross-built for aarch64, tests under qemu-aarch64, and the
#      arm64 packages linked by the C example run under qemu-aarch64.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
jobs=$(nproc)
scratch=$root/build/package_tests

bash scripts/setup.sh

echo "== [1/4] full build and tests"
cmake -S . -B build/ci -G Ninja -DCMAKE_BUILD_TYPE=Release -DSMODP_TRAINER_NATIVE=OFF
cmake --build build/ci -j"$jobs"
(cd build/ci && ctest --output-on-failure -j"$jobs")

echo "== [2/4] installed SDK, examples and amd64 packages"
bash tests/package/install_test.sh build/ci "$scratch/install"
bash tests/package/deb_test.sh build/ci "$scratch/deb_amd64"

echo "== [3/4] runtime tests under AddressSanitizer"
cmake -S . -B build/asan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DSMODP_RUNTIME_ONLY=ON \
  -DSMODP_ASAN=ON
cmake --build build/asan -j"$jobs"
(cd build/asan && ctest --output-on-failure -j"$jobs")

echo "== [4/4] aarch64 cross build, tests and packages under qemu-aarch64"
cmake -S . -B build/aarch64 -G Ninja -DCMAKE_BUILD_TYPE=Release -DSMODP_RUNTIME_ONLY=ON \
  -DCMAKE_TOOLCHAIN_FILE="$root/targets/aarch64/toolchain.cmake"
cmake --build build/aarch64 -j"$jobs"
(cd build/aarch64 && ctest --output-on-failure -j"$jobs")
bash tests/package/deb_test.sh build/aarch64 "$scratch/deb_arm64"
