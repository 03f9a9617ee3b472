#!/usr/bin/env bash
# The static check of the code that runs on the target (docs/static-analysis.md):
#
#   1. cppcheck's own checks (warning, style, performance, portability) over the
#      float32 law and period (generated/*_f32.c, harness/period_f32), the float64 law
#      (generated/heli_reference.c, heli_ctrl.c, heli_api.c), the target
#      start-up and runtime (harness/embedded/target) and the PIL program
#      (harness/embedded/src);
#   2. the MISRA C:2012 addon over what would be flashed: generated/*_f32.c (but
#      heli_api_f32.c, see below), harness/period_f32 and harness/embedded/target.
#
# Every finding fails (exit 1) unless cppcheck-suppressions.txt (first run) or
# misra-suppressions.txt (second run) justifies it; a
# suppression that no longer matches anything fails too (unmatchedSuppression),
# so the file cannot collect stale entries. Run from anywhere:
#   harness/embedded/static-analysis/cppcheck.sh [FILE.c ...]
# Extra files are checked by both runs (tests/test_static_analysis.py passes one with
# known findings to show that the check fails on them).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../../.." && pwd)"
cd "$root"
command -v cppcheck >/dev/null || { echo "cppcheck not found: run tools/bootstrap.sh" >&2; exit 2; }

inc=(-I generated -I harness/period_f32 -I harness/embedded/src -I harness/embedded/target)
common=(--std=c99 --language=c --inline-suppr --error-exitcode=1 --quiet
        --template='{file}:{line}:{severity}:{id}:{message}'
        -D__GNUC__ -D__arm__ -DHELI_PIL_F32=1 -DHELI_PIL_LIBM_TRACE=1 -DHELI_PIL_REAL=float
        -UCASADI_CODEGEN_PREFIX -U_WIN32 -U__WIN32__ -U__CYGWIN__ -UGCC_HASCLASSVISIBILITY -U__cplusplus)

# generated/heli_api_f32.c is left out of the MISRA run: cppcheck 2.10's addon fails on it
# (an exception in its rule 8.9 check, reported as an unsuppressible internalError); the first
# run covers it (docs/static-analysis.md).
misra_code=($(ls generated/*_f32.c | grep -v '/heli_api_f32\.c$') harness/period_f32/heli_period_f32.c
            harness/embedded/target/*.c "$@")
all_code=(generated/*_f32.c harness/period_f32/heli_period_f32.c harness/embedded/target/*.c
          generated/heli_reference.c generated/heli_ctrl.c generated/heli_api.c harness/embedded/src/*.c "$@")

# cppcheck's working files (the addon's .dump files included) go to a temporary directory, never
# next to the sources (generated/ must hold only what codegen wrote)
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
mkdir -p "$work/own" "$work/misra"

rc=0
echo "cppcheck $(cppcheck --version | cut -d' ' -f2): checks over ${#all_code[@]} files" >&2
cppcheck "${common[@]}" "${inc[@]}" --cppcheck-build-dir="$work/own" --suppressions-list="$here/cppcheck-suppressions.txt" \
         --enable=warning,style,performance,portability,information \
         --disable=missingInclude "${all_code[@]}" || rc=1
echo "cppcheck --addon=misra over ${#misra_code[@]} files" >&2
cppcheck "${common[@]}" "${inc[@]}" --cppcheck-build-dir="$work/misra" --suppressions-list="$here/misra-suppressions.txt" \
         --addon=misra --enable=information --disable=missingInclude \
         "${misra_code[@]}" || rc=1
exit $rc
