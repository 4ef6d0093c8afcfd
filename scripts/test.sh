#!/usr/bin/env bash
# The whole test suite: set up, build the host tree with ASan + UBSan and
# -Werror, run every cmocka / Eigen / CLI test (ctest), then the Python tools'
# tests (pytest) against the same build.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh
cmake --preset host-debug >/dev/null
cmake --build --preset host-debug
ctest --preset host-debug
PLUMB_HOSTSIM="$PWD/build/host-debug/plumb-hostsim" .venv/bin/python -m pytest -q tools/tests
