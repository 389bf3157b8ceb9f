#!/usr/bin/env bash
# Prints the benchmark figures of the DEM core (not a test), every one named with the CPU it ran on:
#   1. the reference packings beside YADE and LIGGGHTS (../shared/bench/peers/run.sh), ours and theirs
#      in turn RUNS times, with the median of the pair-by-pair ratios (the machine's speed drifts);
#   2. each SIMD target this CPU has, on sph24k (DEM_SIMD=NAME);
#   3. 1 -> 2 threads on both packings (median ratio of RUNS interleaved pairs);
#   4. O(N): per-sphere-step time of dense-3r at 32,000 elements against 8,000 (each generated once);
#   5. under load: two 2-thread runs at once on the same cores, each against its time alone.
# Usage: bench/figures.sh [BUILD_DIR] [STEPS]     (default build/, 1000 steps)
# RUNS (default 5) interleaved runs per ratio; PEERS=0 skips YADE and LIGGGHTS; DENSE3R_DIR keeps section
# 4's generated packings between runs. Run it on a quiet machine.
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD=${1:-build}; STEPS=${2:-1000}; RUNS=${RUNS:-5}
BENCH="$BUILD/bench/dem-bench"
SHARED=${SHARED:-../shared/bench}
[ -x "$BENCH" ] || { echo "no $BENCH: build first (cmake --build $BUILD)"; exit 1; }
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT

# sphere-steps/s of one dem-bench run (its JSON line kept in $tmp/last.json).
rate() { "$BENCH" --repeat 1 "$@" > "$tmp/last.json"; python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["sphere_steps_per_s"])' "$tmp/last.json"; }
wall() { python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["wall_s"])' "$1"; }
# "min median max" of the numbers on stdin.
stats() { python3 -c 'import sys,statistics as s; v=[float(x) for x in sys.stdin.read().split()]; print("%.3g %.3g %.3g (n=%d)" % (min(v), s.median(v), max(v), len(v)))'; }

echo "== CPU: $(lscpu | sed -n 's/^Model name: *//p'), $(nproc) CPUs; vector flags:" \
  "$(grep -o -w -E 'avx2|avx512f|avx512bw|avx512vl|fma' /proc/cpuinfo | sort -u | tr '\n' ' ')"
echo "== SIMD target used by default: $("$BENCH" --case dense-1r --elements 200 --steps 1 --threads 1 |
  python3 -c 'import json,sys; print(json.load(sys.stdin)["simd"])')"

echo "== 1. reference packings, 2 threads / 2 MPI ranks, $STEPS steps, $RUNS interleaved runs (sphere-steps/s)"
for p in sph24k clu24k; do
  : > "$tmp/ours"; : > "$tmp/yade"; : > "$tmp/lig"; : > "$tmp/r_yade"; : > "$tmp/r_lig"
  for _ in $(seq "$RUNS"); do
    ours=$(rate --packing "$SHARED/$p.txt" --threads 2 --steps "$STEPS"); echo "$ours" >> "$tmp/ours"
    if [ "${PEERS:-1}" = 1 ]; then
      "$SHARED/peers/run.sh" "$SHARED/$p.txt" "$STEPS" > "$tmp/peers" 2>&1 || true
      yade=$(sed -n 's/^YADE .*sphere_steps_per_s=\([^ ]*\).*/\1/p' "$tmp/peers")
      # LIGGGHTS' last "Loop time of T on 2 procs for N steps with A atoms": A N / T.
      lig=$(sed -n 's/^LIGGGHTS Loop time of \([^ ]*\) on [0-9]* procs for \([0-9]*\) steps with \([0-9]*\) atoms.*/\1 \2 \3/p' "$tmp/peers" |
        tail -1 | awk '{ if ($1 > 0) printf "%.4g", $3 * $2 / $1 }')
      if [ -n "$yade" ]; then echo "$yade" >> "$tmp/yade"; echo "$ours $yade" | awk '{print $1/$2}' >> "$tmp/r_yade"; fi
      if [ -n "$lig" ]; then echo "$lig" >> "$tmp/lig"; echo "$ours $lig" | awk '{print $1/$2}' >> "$tmp/r_lig"; fi
    fi
  done
  echo "-- $p: demservice $(stats < "$tmp/ours")"
  [ -s "$tmp/lig" ] && echo "   LIGGGHTS $(stats < "$tmp/lig"); ours / LIGGGHTS $(stats < "$tmp/r_lig")"
  [ -s "$tmp/yade" ] && echo "   YADE $(stats < "$tmp/yade"); ours / YADE $(stats < "$tmp/r_yade")"
done

echo "== 2. each SIMD target on sph24k, 2 threads (sphere-steps/s)"
targets=$(DEM_SIMD=none "$BENCH" --case dense-1r --elements 200 --steps 1 --threads 1 2>&1 >/dev/null |
  sed -n 's/.*(this CPU: \([^)]*\)).*/\1/p' | tr -d ',')
for t in $targets; do
  echo "-- $t: $(DEM_SIMD=$t rate --packing "$SHARED/sph24k.txt" --threads 2 --steps "$STEPS")"
done

echo "== 3. 1 -> 2 threads, $RUNS interleaved pairs (ratio of sphere-steps/s)"
for p in sph24k clu24k; do
  : > "$tmp/ratio"
  for _ in $(seq "$RUNS"); do
    one=$(rate --packing "$SHARED/$p.txt" --threads 1 --steps "$STEPS")
    two=$(rate --packing "$SHARED/$p.txt" --threads 2 --steps "$STEPS")
    echo "$two $one" | awk '{print $1/$2}' >> "$tmp/ratio"
  done
  echo "-- $p: $(stats < "$tmp/ratio")"
done

echo "== 4. O(N): dense-3r at 2 threads, time per sphere-step at 32,000 elements / at 8,000"
# Each size is generated once (minutes at 32,000) and saved; the runs time the saved packings.
# DENSE3R_DIR keeps them there between runs (generated only if missing).
dense=${DENSE3R_DIR:-$tmp}
for n in 8000 32000; do
  [ -s "$dense/dense3r-$n.txt" ] ||
    "$BENCH" --repeat 1 --case dense-3r --elements $n --threads 2 --steps 1 --save-packing "$dense/dense3r-$n.txt" > /dev/null
done
: > "$tmp/ratio"
for _ in $(seq "$RUNS"); do
  small=$(rate --packing "$dense/dense3r-8000.txt" --threads 2 --steps "$STEPS")
  large=$(rate --packing "$dense/dense3r-32000.txt" --threads 2 --steps "$STEPS")
  echo "$small $large" | awk '{print $1/$2}' >> "$tmp/ratio"
done
echo "-- 96,000 / 24,000 spheres: $(stats < "$tmp/ratio")"

echo "== 5. under load: two 2-thread runs at once on the same cores, time / time alone"
for p in sph24k clu24k; do
  : > "$tmp/ratio"
  for _ in $(seq "$RUNS"); do
    "$BENCH" --repeat 1 --packing "$SHARED/$p.txt" --threads 2 --steps "$STEPS" > "$tmp/alone.json"
    "$BENCH" --repeat 1 --packing "$SHARED/$p.txt" --threads 2 --steps "$STEPS" > "$tmp/a.json" &
    "$BENCH" --repeat 1 --packing "$SHARED/$p.txt" --threads 2 --steps "$STEPS" > "$tmp/b.json"
    wait
    alone=$(wall "$tmp/alone.json")
    for f in a b; do echo "$(wall "$tmp/$f.json") $alone" | awk '{print $1/$2}' >> "$tmp/ratio"; done
  done
  echo "-- $p: $(stats < "$tmp/ratio")"
done
# A small system (900 spheres, a fraction of a millisecond per step: where spinning barriers collapsed).
: > "$tmp/ratio"
for _ in $(seq "$RUNS"); do
  "$BENCH" --repeat 1 --case dense-3r --elements 300 --threads 2 --warmup 0 --steps $((STEPS * 10)) > "$tmp/alone.json"
  "$BENCH" --repeat 1 --case dense-3r --elements 300 --threads 2 --warmup 0 --steps $((STEPS * 40)) > "$tmp/b.json" &
  sleep 3  # the competitor is past its preparation
  "$BENCH" --repeat 1 --case dense-3r --elements 300 --threads 2 --warmup 0 --steps $((STEPS * 10)) > "$tmp/a.json"
  wait
  echo "$(wall "$tmp/a.json") $(wall "$tmp/alone.json")" | awk '{print $1/$2}' >> "$tmp/ratio"
done
echo "-- dense-3r 300 elements beside a busy one: $(stats < "$tmp/ratio")"
