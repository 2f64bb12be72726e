#!/usr/bin/env bash
# The main job: set up the machine, build, and run `smodp demo` — demonstrations on the
# simulated robot, training, int8 conversion, closed-loop evaluation of the float32 and int8
# models side by side, predicted-skill accuracy and memory per expert. Extra arguments go to
# `smodp demo` (see `smodp demo --help`).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cmake -S . -B build/release -G Ninja -DCMAKE_BUILD_TYPE=Release -DSMODP_BUILD_TESTS=OFF \
  -DSMODP_BUILD_BENCH=OFF
cmake --build build/release -j"$(nproc)" --target smodp
exec build/release/apps/smodp/smodp demo --out out/demo "$@"
