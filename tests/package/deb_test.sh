#!/usr/bin/env bash
# The Debian packages as a robot installs them: built by CPack from BUILD_DIR, unpacked into a
# scratch root (dpkg -x, no root rights or chroot needed), their control fields checked, the C
# example built against the unpacked libsmodp-dev and run on the shipped model. For an arm64
# build tree the example is cross-compiled and run under qemu-aarch64; for amd64 the packaged
# smodp tool also runs under qemu-x86_64 on a CPU without AVX (the architecture's baseline).
#   deb_test.sh BUILD_DIR WORK_DIR
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
build=$(cd "$1" && pwd)
work=$2
model=$root/targets/sim/policies/edge_multi.smodp
rm -rf "$work" && mkdir -p "$work/debs" "$work/root"

(cd "$build" && cpack -G DEB -B "$work/debs" > "$work/cpack.log")
arch=$(grep -oP 'CPACK_DEBIAN_PACKAGE_ARCHITECTURE "\K[^"]+' "$build/CPackConfig.cmake")
for deb in "$work"/debs/*.deb; do
  pkg=$(dpkg-deb -f "$deb" Package)
  [ "$(dpkg-deb -f "$deb" Architecture)" = "$arch" ] || { echo "FAIL: $pkg is not $arch" >&2; exit 1; }
  printf '  %-14s %8s KiB installed  Depends: %s\n' "$pkg" "$(dpkg-deb -f "$deb" Installed-Size)" \
    "$(dpkg-deb -f "$deb" Depends)"
  dpkg -x "$deb" "$work/root"
done
for pkg in libsmodp0 libsmodp-dev; do
  ls "$work"/debs/${pkg}_*_"$arch".deb > /dev/null
done
dev=$(ls "$work"/debs/libsmodp-dev_*.deb)
dpkg-deb -f "$dev" Depends | grep -q "libsmodp0 (= " || { echo "FAIL: dev must depend on its runtime" >&2; exit 1; }
usr=$work/root/usr
lib=$(dirname "$(find "$usr" -name 'libsmodp.so.0' | head -1)")
[ -e "$lib/libsmodp.so" ] || { echo "FAIL: libsmodp-dev has no libsmodp.so link" >&2; exit 1; }

if [ "$arch" = arm64 ]; then
  cmake -S "$root/examples/c" -B "$work/example" -G Ninja -DCMAKE_BUILD_TYPE=Release \
    -DCMAKE_TOOLCHAIN_FILE="$root/targets/aarch64/toolchain.cmake" \
    -DCMAKE_FIND_ROOT_PATH="$usr;/usr/aarch64-linux-gnu" -DCMAKE_PREFIX_PATH="$usr" \
    > "$work/example.log"
  cmake --build "$work/example" >> "$work/example.log"
  file "$work/example/smodp_example_c" | grep -q aarch64
  qemu-aarch64-static -L /usr/aarch64-linux-gnu -E LD_LIBRARY_PATH="$lib" \
    "$work/example/smodp_example_c" "$model" | head -3
else
  cmake -S "$root/examples/c" -B "$work/example" -G Ninja -DCMAKE_BUILD_TYPE=Release \
    -DCMAKE_PREFIX_PATH="$usr" > "$work/example.log"
  cmake --build "$work/example" >> "$work/example.log"
  LD_LIBRARY_PATH=$lib "$work/example/smodp_example_c" "$model" | head -3
  # The packaged tool must run on any x86-64: AVX/AVX-512 code (ymm/zmm registers) may only
  # be in the runtime's kernels, which run only where the CPU reports the feature. qemu's
  # emulation executes instructions a -cpu model lacks, so this is read off the machine code:
  # of the build tree's tool, which is the packaged one before stripping (the package has no
  # symbols to attribute code to functions).
  tool=$usr/bin/smodp
  [ -x "$tool" ] || { echo "FAIL: smodp-tools has no smodp" >&2; exit 1; }
  unstripped=$build/apps/smodp/smodp
  wide=$(objdump -d --no-show-raw-insn -C "$unstripped" |
    awk '/^[0-9a-f]+ <.*>:$/ {fn=$0; next} /%[yz]mm/ {print fn}' | sort -u |
    grep -v '<[^(]*smodp::runtime::' || true)
  if [ -n "$wide" ]; then
    echo "FAIL: AVX code outside the runtime's dispatched kernels (built with -march=native?):" >&2
    echo "$wide" | head -5 >&2
    exit 1
  fi
  # Under a CPU model without AVX the runtime's dispatch picks its scalar path (CPUID says so)
  # and the tool's chunk equals the native scalar one.
  qemu-x86_64-static -cpu Nehalem "$tool" verify "$model"
  qemu-x86_64-static -cpu Nehalem "$tool" act --model "$model" --random --seed 1 > "$work/act_baseline.json"
  "$tool" act --model "$model" --random --seed 1 --kernel scalar > "$work/act_native.json"
  diff -q "$work/act_baseline.json" "$work/act_native.json"
  # Training steps too: the trainer's matrix products are where a -march=native build would
  # use AVX-512 (SMODP_TRAINER_NATIVE).
  "$tool" sim collect --suite multi --tasks 0 --demos 1 --image-size 64 --out "$work/data" 2>/dev/null
  qemu-x86_64-static -cpu Nehalem "$tool" train --config tiny --data "$work/data" \
    --annotations "$work/data/annotations.json" --steps 2 --batch 2 --threads 1 --quiet \
    --out "$work/train" > "$work/train.log" 2>&1 || { cat "$work/train.log"; exit 1; }
  [ -s "$work/train/model.safetensors" ] || { echo "FAIL: no model from the baseline run" >&2; exit 1; }
  [ -f "$usr/lib/systemd/system/smodp-node.service" ] || { echo "FAIL: no service unit" >&2; exit 1; }
fi
echo "deb_test: $arch packages install, link and run"
