#!/usr/bin/env bash
# The main job: set up, build, then run the pipeline end to end on the `edge` config:
# a checkpoint -> the int8 .smodp model -> its report (config, sizes, arena plan, checksums).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cmake -S . -B build/release -G Ninja -DCMAKE_BUILD_TYPE=Release -DSMODP_BUILD_TESTS=OFF \
  -DSMODP_BUILD_BENCH=OFF
cmake --build build/release -j"$(nproc)" --target smodp
smodp=build/release/sdk/smodp
out=out/demo
mkdir -p "$out"
echo "== smodp init: a randomly initialised edge checkpoint"
"$smodp" init --config edge --seed 0 -o "$out/edge.safetensors"
echo "== smodp convert: int8 experts, memory plan, checksums"
"$smodp" convert "$out/edge.safetensors" -o "$out/edge.smodp" --quantize experts
echo "== smodp verify"
"$smodp" verify "$out/edge.smodp"
echo "== smodp inspect"
"$smodp" inspect "$out/edge.smodp"
