#!/usr/bin/env bash
# The SDK as a user links it: installed into a scratch prefix, then the examples (examples/c
# through find_package and pkg-config, examples/cpp through find_package) built against that
# prefix alone and run on the shipped model.
#   install_test.sh BUILD_DIR WORK_DIR
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
build=$1
work=$2
model=$root/targets/sim/policies/edge_multi.smodp
rm -rf "$work" && mkdir -p "$work"
prefix=$work/prefix

cmake --install "$build" --prefix "$prefix" > "$work/install.log"
echo "installed into $prefix: $(find "$prefix" -type f | wc -l) files"
# Nothing installed may name the source or the build tree.
if grep -rlI -e "$root" -e "$(cd "$build" && pwd)" "$prefix" --exclude-dir=doc; then
  echo "FAIL: the files above name the source or build tree" >&2
  exit 1
fi
# Installed binaries find their libraries relative to themselves, not through a build path.
if readelf -d "$prefix/bin/smodp" | grep -E "R(UN)?PATH" | grep -q -e "$root"; then
  echo "FAIL: the installed smodp has a build-tree RPATH" >&2
  exit 1
fi

for ex in c cpp; do
  cmake -S "$root/examples/$ex" -B "$work/example_$ex" -G Ninja -DCMAKE_BUILD_TYPE=Release \
    -DCMAKE_PREFIX_PATH="$prefix" > "$work/example_$ex.log"
  cmake --build "$work/example_$ex" >> "$work/example_$ex.log"
done
libdir=$(dirname "$(find "$prefix" -name 'libsmodp.so.*' | head -1)")
LD_LIBRARY_PATH=$libdir "$work/example_c/smodp_example_c" "$model" > "$work/c.out"
"$work/example_cpp/smodp_example_cpp" "$model" > "$work/cpp.out"
head -2 "$work/c.out"
head -2 "$work/cpp.out"
# The C API and PolicyRunner compute the same chunk for the same observation and seed.
diff <(tail -n +2 "$work/c.out") <(tail -n +2 "$work/cpp.out")

# pkg-config, the way a Makefile-based controller links the C API.
mkdir -p "$work/pkgconfig"
PKG_CONFIG_PATH=$libdir/pkgconfig make -s -C "$work/pkgconfig" -f "$root/examples/c/Makefile" \
  SRC="$root/examples/c/main.c" > /dev/null
LD_LIBRARY_PATH=$libdir "$work/pkgconfig/smodp_example_c" "$model" | diff - "$work/c.out"
echo "install_test: examples built against the installed SDK agree"
