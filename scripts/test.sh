#!/usr/bin/env bash
# The whole test suite: set up, build the host tree twice (Debug with ASan +
# UBSan, and the optimised Release build the demo and benchmarks use; both
# -Werror), run every cmocka / Eigen / CLI test (ctest) on each, the Python
# tools' tests (pytest) against the Debug build, the board images (board:
# the flashable one; board-qemu: the one the QEMU test boots, which must
# match plumb-hostsim bit for bit), and the bus integration tests on a real
# kernel CAN stack (tests/vm/run.sh: natively or in a VM); the static
# analysis gates (scripts/static.sh), fuzzing (scripts/fuzz.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh --vm --board --fuzz --static
for preset in host-debug host-release; do
  cmake --preset "$preset" >/dev/null
  cmake --build --preset "$preset"
  ctest --preset "$preset"
done
# ThreadSanitizer: the threaded race tests only (tests/regression/test_races_*.c,
# the sample ISR on one thread, the main loop on the other); any report fails.
cmake --preset host-tsan >/dev/null
cmake --build --preset host-tsan --target $(for f in tests/regression/test_races_*.c; do
  n=$(basename "$f" .c); printf 'regression_%s ' "${n#test_}"; done)
ctest --preset host-tsan # TSAN_OPTIONS halt_on_error=1 exitcode=66: the preset
for preset in board board-qemu; do
  cmake --preset "$preset" >/dev/null
  cmake --build --preset "$preset"
done
# Static analysis gates: cppcheck (+ MISRA C:2012) and clang-tidy, pinned
# versions, zero findings outside tests/static/misra-deviations.md
./scripts/static.sh
PLUMB_REQUIRE_QEMU=1 PLUMB_HOSTSIM="$PWD/build/host-debug/plumb-hostsim" \
  .venv/bin/python -m pytest -q tools/tests tests/regression
./scripts/fuzz.sh # libFuzzer + hypothesis, PLUMB_FUZZ_SECONDS (60) each: tests/fuzz/README.md
tests/vm/run.sh
