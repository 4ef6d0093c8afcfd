#!/usr/bin/env bash
# The main job: set up, build the host simulator (Release) and replay the
# bundled recording data/demo.csv through all three estimators.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh
cmake --preset host-release >/dev/null
cmake --build --preset host-release
.venv/bin/plumb-demo --hostsim build/host-release/plumb-hostsim --input data/demo.csv \
  --out build/demo "$@"
