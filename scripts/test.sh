#!/usr/bin/env bash
# The whole test suite: set up, build the host tree twice (Debug with ASan +
# UBSan, and the optimised Release build the demo and benchmarks use; both
# -Werror), run every cmocka / Eigen / CLI test (ctest) on each, the Python
# tools' tests (pytest) against the Debug build, the board images (board:
# the flashable one; board-qemu: the one the QEMU test boots, which must
# match plumb-hostsim bit for bit), and the bus integration tests on a real
# kernel CAN stack (tests/vm/run.sh: natively or in a VM).
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh --vm --board
for preset in host-debug host-release; do
  cmake --preset "$preset" >/dev/null
  cmake --build --preset "$preset"
  ctest --preset "$preset"
done
for preset in board board-qemu; do
  cmake --preset "$preset" >/dev/null
  cmake --build --preset "$preset"
done
PLUMB_REQUIRE_QEMU=1 PLUMB_HOSTSIM="$PWD/build/host-debug/plumb-hostsim" \
  .venv/bin/python -m pytest -q tools/tests tests/regression
tests/vm/run.sh
