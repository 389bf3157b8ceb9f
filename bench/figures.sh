#!/usr/bin/env bash
# Prints the benchmark figures of the DEM core (not a test): the reference packings beside YADE and
# LIGGGHTS in the same run, thread scaling and O(N) growth on generated dense packings.
# Usage: bench/figures.sh [BUILD_DIR] [STEPS]     (default build/, 1000 steps)
# Run it on a quiet machine: each figure is the median of REPEAT timed blocks (default 3).
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD=${1:-build}; STEPS=${2:-1000}; REPEAT=${REPEAT:-3}
BENCH="$BUILD/bench/dem-bench"
SHARED=${SHARED:-../shared/bench}
[ -x "$BENCH" ] || { echo "no $BENCH: build first (cmake --build $BUILD)"; exit 1; }

run() { "$BENCH" --repeat "$REPEAT" "$@"; }

echo "== reference packings, 2 threads, $STEPS steps (walls still, friction 30 deg, damping 0.2)"
for p in sph24k clu24k; do
  echo "-- $p: demservice"; run --packing "$SHARED/$p.txt" --threads 2 --steps "$STEPS"
  if [ "${PEERS:-1}" = 1 ] && [ -x "$SHARED/peers/run.sh" ]; then
    echo "-- $p: peers"; "$SHARED/peers/run.sh" "$SHARED/$p.txt" "$STEPS" || echo "peers failed"
  fi
done
echo "== dense-3r, 8,000 elements (24,000 spheres), 1 and 2 threads"
for t in 1 2; do run --case dense-3r --elements 8000 --threads "$t" --steps "$STEPS"; done
echo "== O(N): dense-3r at 2 threads"
for n in 1000 8000 32000; do run --case dense-3r --elements "$n" --threads 2 --steps "$STEPS"; done
