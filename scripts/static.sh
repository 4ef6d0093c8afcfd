#!/usr/bin/env bash
# Static analysis gates (issue 11), with the tool versions they were written
# for (Debian 12's packages: cppcheck 2.10, clang-tidy-14; another version
# finds other things, so it is refused rather than trusted):
#
#   cppcheck, general checks (warning, style, performance, portability and
#     the errors), over the board build (firmware/, hal/stm32f4/,
#     hal/drivers/; its compile_commands.json, the Cortex-M4's predefined
#     macros, the arm32 platform);
#   cppcheck's MISRA C:2012 addon over the same build, judged in firmware/,
#     hal/stm32f4/ and hal/include/;
#   clang-tidy-14 with the checked-in .clang-tidy over the host build's
#     sources (firmware/, hal/, host_sim/; not tests/).
#
# The deviations (MISRA rules, or a rule at given files/lines, each with its
# category and a reason; cppcheck findings judged false; the generated code's
# exclusion) are the table of tests/static/misra-deviations.md, judged by
# tests/static/gate.py. Prints one summary line per tool and fails (exit 1)
# on any finding no deviation covers, or a deviation that covers nothing;
# exit 2 when a tool is missing or of another version.
#
#   ./scripts/static.sh        the gates
#   ./scripts/static.sh -v     also each deviation with the count it covers
#
# Needs scripts/setup.sh --static (cppcheck, clang-tidy-14 and the board's
# cross compiler, for the board's compile commands). Configures what it
# needs in build/static/ (board and host, configure only: no compile), on a
# fresh clone too; the raw outputs stay there (cppcheck-general.txt,
# cppcheck-misra.txt, clang-tidy.txt). One to three minutes on 2 cores (cppcheck
# keeps its results per file in build/static and redoes only what changed).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD

VERBOSE=()
for arg in "$@"; do
  case "$arg" in
    -v|--verbose) VERBOSE=(-v) ;;
    -h|--help) sed -n '2,30p' "$0"; exit 0 ;;
    *) echo "static: unknown option $arg (try --help)" >&2; exit 2 ;;
  esac
done

CPPCHECK_VERSION="2.10"  # Debian 12: cppcheck 2.10-2
TIDY_MAJOR="14"          # Debian 12: clang-tidy-14 (14.0.6)
need() {
  command -v "$1" >/dev/null 2>&1 || {
    echo "static: $1 not found (./scripts/setup.sh --static installs it)" >&2; exit 2; }
}
need cppcheck
need clang-tidy-14
need run-clang-tidy-14
need arm-none-eabi-gcc
need python3
v=$(cppcheck --version)
if [ "$v" != "Cppcheck $CPPCHECK_VERSION" ]; then
  echo "static: this is '$v'; the gates are written for Cppcheck $CPPCHECK_VERSION" \
       "(Debian 12's cppcheck): another version reports other findings" >&2
  exit 2
fi
v=$(clang-tidy-14 --version | sed -n 's/.*LLVM version \([0-9][0-9]*\)\..*/\1/p')
if [ "$v" != "$TIDY_MAJOR" ]; then
  echo "static: clang-tidy-14 reports LLVM version '${v:-?}'; the gates are written for" \
       "clang-tidy $TIDY_MAJOR (Debian 12's clang-tidy-14)" >&2
  exit 2
fi

OUT=build/static
mkdir -p "$OUT"
# The compile commands: the board image (the preset's flags and defines)
# and the host build without the tests.
cmake --preset board -B "$OUT/board" >"$OUT/configure-board.log" 2>&1 || {
  cat "$OUT/configure-board.log" >&2; echo "static: configuring the board build failed" >&2; exit 2; }
cmake --preset host-debug -B "$OUT/host" -DPLUMB_TESTS=OFF >"$OUT/configure-host.log" 2>&1 || {
  cat "$OUT/configure-host.log" >&2; echo "static: configuring the host build failed" >&2; exit 2; }

# What arm-none-eabi-gcc -mcpu=cortex-m4 -mfpu=fpv4-sp-d16 -mfloat-abi=hard
# predefines and the sources test (the Cortex-M4 paths, not the x86 ones);
# with -D, cppcheck checks this one configuration.
TARGET_DEFS=(-D__arm__ -D__thumb2__ -D__ARM_ARCH_7EM__ -D__ARM_FP=4 -D__ARM_FEATURE_DSP=1
             -D__GNUC__=12)
CPPCHECK=(cppcheck --project="$OUT/board/compile_commands.json" --platform=arm32-wchar_t4
          --std=c11 "${TARGET_DEFS[@]}" -j 2 -q
          --template='{file}:{line}:{column}:{severity}:{id}:{message}')
# Each run keeps its work files (and cppcheck's dump files) in its own
# build dir, never beside the sources.
mkdir -p "$OUT/cppcheck-general" "$OUT/cppcheck-misra"
"${CPPCHECK[@]}" --enable=warning,style,performance,portability \
  --cppcheck-build-dir="$OUT/cppcheck-general" 2>"$OUT/cppcheck-general.txt" || {
  tail -n 20 "$OUT/cppcheck-general.txt" >&2; echo "static: cppcheck failed" >&2; exit 2; }
"${CPPCHECK[@]}" --addon=misra \
  --cppcheck-build-dir="$OUT/cppcheck-misra" 2>"$OUT/cppcheck-misra.txt" || {
  tail -n 20 "$OUT/cppcheck-misra.txt" >&2; echo "static: cppcheck (MISRA) failed" >&2; exit 2; }

# clang-tidy: every firmware/, hal/, host_sim/ source of the host build but
# the generated codec; the configuration is ./.clang-tidy. -Wno-error: the
# build's -Werror would make clang's own warnings compile errors; they are
# reported as warnings (clang-diagnostic-*), findings all the same.
ROOT_RE=$(python3 -c 'import re, sys; print(re.escape(sys.argv[1]))' "$ROOT")
tidy_rc=0
run-clang-tidy-14 -clang-tidy-binary "$(command -v clang-tidy-14)" -p "$OUT/host" -j 2 -quiet \
  -extra-arg=-Wno-error "^$ROOT_RE/(?!firmware/src/gen/)(firmware|hal|host_sim)/" \
  >"$OUT/clang-tidy.txt" 2>&1 || tidy_rc=$?

python3 tests/static/gate.py --root "$ROOT" --deviations tests/static/misra-deviations.md \
  --general "$OUT/cppcheck-general.txt" --misra "$OUT/cppcheck-misra.txt" \
  --tidy "$OUT/clang-tidy.txt" --tidy-rc "$tidy_rc" "${VERBOSE[@]}"
