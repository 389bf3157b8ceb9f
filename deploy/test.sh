#!/usr/bin/env bash
# The project's one test command (README and .ci/run both call it): install dependencies,
# configure a Release build in build/, build everything, run the whole CTest suite.
set -euo pipefail
cd "$(dirname "$0")/.."
deploy/bootstrap.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j"$(nproc)"
ctest --test-dir build --output-on-failure -j"$(nproc)" --timeout 900 "$@"
