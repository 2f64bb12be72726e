#!/bin/sh
# libsmodp.so exports the C API and nothing else, under the major version's SONAME.
#   check_exports.sh LIBRARY NM READELF
set -eu
lib=$1
nm=${2:-nm}
readelf=${3:-readelf}
syms=$("$nm" -D --defined-only "$lib" | awk '$2 != "A" {print $3}' | sed 's/@.*//')
bad=$(printf '%s\n' "$syms" | grep -v '^smodp_' || true)
if [ -n "$bad" ]; then
  echo "exported beyond smodp_*:"
  printf '%s\n' "$bad" | head -20
  exit 1
fi
for f in smodp_version smodp_options_init smodp_observation_init smodp_arena_bytes smodp_open \
         smodp_info smodp_act smodp_reset smodp_last_error smodp_status_string smodp_close \
         smodp_limits_create smodp_limits_apply smodp_scheduler_create smodp_scheduler_tick; do
  printf '%s\n' "$syms" | grep -qx "$f" || { echo "missing export $f"; exit 1; }
done
"$readelf" -d "$lib" | grep -q 'SONAME.*\[libsmodp\.so\.[0-9]*\]' || { echo "no SONAME"; exit 1; }
echo "$(printf '%s\n' "$syms" | wc -l) symbols exported, all smodp_*"
