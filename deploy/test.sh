#!/usr/bin/env bash
# The project's one test command (README and .ci/run both call it): install dependencies,
# configure a Release build in build/, build everything, run the whole CTest suite, check the
# deployment files, then a short fuzz run (below).
set -euo pipefail
cd "$(dirname "$0")/.."
deploy/bootstrap.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j"$(nproc)"
ctest --test-dir build --output-on-failure -j"$(nproc)" --timeout 900 "$@"

# The deployment files (systemd, Kubernetes, Slurm, Dockerfile): lint, parse, flags (deploy/check.sh).
deploy/check.sh build

# Fuzzing (tests/fuzz, issues 6 and 23): the libFuzzer targets over request validation, packing
# parsing, a worker's uploads and experiment/campaign checks,
# built with clang, ASan and UBSan in build-fuzz/ (only those targets), then a short run of a fixed
# number of inputs from the seed corpus (README, "Fuzzing", has the longer run). New inputs go to
# build-fuzz/corpus/, not to the source tree. DEM_FUZZ_RUNS=0 skips this step.
FUZZ_RUNS="${DEM_FUZZ_RUNS:-50000}"
if [ "$FUZZ_RUNS" != 0 ]; then
  cmake -S . -B build-fuzz -DDEM_FUZZ=ON -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=RelWithDebInfo -DDEM_NATIVE=OFF
  cmake --build build-fuzz -j"$(nproc)" --target fuzz_submission fuzz_packing fuzz_worker_upload fuzz_experiment
  for target in submission packing worker_upload experiment; do
    mkdir -p "build-fuzz/corpus/$target"
    "build-fuzz/tests/fuzz/fuzz_$target" -runs="$FUZZ_RUNS" -seed=1 -timeout=10 -rss_limit_mb=2048 -max_len=4096 \
      -print_final_stats=1 "build-fuzz/corpus/$target" "tests/fuzz/corpus/$target"
  done
fi
