#!/usr/bin/env bash
# The paper's job at the paper's size through the service (issue 18): from an empty database, a
# dem-server and workers on this machine, one case at a time:
#   default     demctl submit triaxial --rd 73 --sigma3 200       (every other flag at its default:
#               8,000 3R elements, the paper's Table 2 3R material, sigma0 1 kPa, shear to 20 %)
#   sweep       demctl sweep triaxial --rd 73 --sigma3 100,200,300 (the paper's three predictions)
#   quickstart  the submit line of deploy/quickstart.sh (300 elements, growth 2e-4, snapshots), then
#               deploy/quickstart.sh itself, timed whole (its build step finds everything built)
# For each case it prints one row per stage of every job the case ran (the server's porosity-bounds
# and preparation jobs included): job, kind, stage, steps, seconds, steps/s; then the case's wall time
# from the first submit to the last job's end, and the CPU. It writes OUT/<case>/jobs.json and each
# job's result.json. A benchmark, not a test: nothing is asserted.
#
# Usage: bench/paper_scale.sh [--cases default,sweep,quickstart] [--workers W] [--threads T]
#        [--build DIR] [--out DIR] [-- EXTRA JOB FLAGS]
# Default: 1 worker on $(nproc) threads for default and quickstart, and $(nproc) one-thread workers for
# sweep (its three shears run side by side; its bounds and preparation jobs then run on one thread).
# EXTRA JOB FLAGS go to every submit (e.g. -- --elements 1000 to try the script on a smaller sample).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/.." && pwd)
cases=default,sweep,quickstart workers="" threads="" build=$root/build out=$root/build/paper_scale
extra=()
while [[ $# -gt 0 ]]; do
  case $1 in
    --cases) cases=$2; shift 2 ;;
    --workers) workers=$2; shift 2 ;;
    --threads) threads=$2; shift 2 ;;
    --build) build=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    --) shift; extra=("$@"); break ;;
    *) echo "unknown argument $1: allowed --cases --workers --threads --build --out -- FLAGS" >&2; exit 2 ;;
  esac
done
demctl=$build/client/demctl server_bin=$build/server/dem-server worker_bin=$build/worker/dem-worker
for b in "$demctl" "$server_bin" "$worker_bin"; do
  [[ -x $b ]] || { echo "no $b: build first (cmake --build $build)" >&2; exit 2; }
done
cpu=$(lscpu | sed -n 's/^Model name: *//p' | head -1)
family=$(lscpu | sed -n 's/^CPU family: *//p' | head -1)
model=$(lscpu | sed -n 's/^Model: *//p' | head -1)
if grep -q avx512f /proc/cpuinfo; then simd=AVX-512; elif grep -q avx2 /proc/cpuinfo; then simd=AVX2; else simd="no AVX2"; fi
mkdir -p "$out"
# shellcheck source=deploy/start_server.sh
. "$root/deploy/start_server.sh"

pids=()
stop_all() {
  for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
  for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done
  pids=()
}
trap stop_all EXIT

# start_service DIR NWORKERS THREADS: a server on a fresh database in DIR and its workers.
start_service() {
  local dir=$1 n=$2 t=$3 address
  rm -rf "$dir" && mkdir -p "$dir"
  start_dem_server "$server_bin" "$dir" || { echo "paper_scale: no server" >&2; exit 1; }
  pids+=("$dem_server_pid")
  address=$dem_server_address
  export DEMCTL_SERVER=$address
  for w in $(seq "$n"); do
    "$worker_bin" --server "$address" --threads "$t" --name "bench-$w" 2> "$dir/worker-$w.log" &
    pids+=($!)
  done
}

# report DIR CASE: every job's stages and the case's totals.
report() {
  local dir=$1 name=$2 id
  "$demctl" jobs --format json > "$dir/jobs.json"
  for id in $(python3 -c 'import json,sys; [print(j["id"]) for j in json.load(open(sys.argv[1])) if j["state"] == "succeeded"]' "$dir/jobs.json"); do
    "$demctl" results "$id" --format json --out "$dir/result-$id.json" > /dev/null
  done
  python3 - "$dir" "$name" "$cpu (family $family model $model, $simd)" <<'PY'
import glob, json, os, sys
d, name, cpu = sys.argv[1], sys.argv[2], sys.argv[3]
jobs = json.load(open(os.path.join(d, "jobs.json")))
print(f"\n== {name}: {len(jobs)} jobs, CPU {cpu}")
print(f"{'job':>4} {'kind':<16} {'worker':<8} {'stage':<22} {'steps':>10} {'seconds':>9} {'steps/s':>9}")
total_steps = 0
for j in sorted(jobs, key=lambda j: j["id"]):
    path = os.path.join(d, f"result-{j['id']}.json")
    if j["state"] != "succeeded" or not os.path.exists(path):
        print(f"{j['id']:>4} {j['kind']:<16} {j['worker']:<8} {j['state']}: {j.get('error', '')}")
        continue
    r = json.load(open(path))
    for t in r.get("stage_times", []):
        rate = f"{t['steps_per_s']:.0f}" if t.get("steps_per_s") else "-"
        note = " (resumed)" if t.get("resumed") else ""
        print(f"{j['id']:>4} {j['kind']:<16} {j['worker']:<8} {t['stage'] + note:<22} {t['steps']:>10,} "
              f"{t['seconds']:>9.1f} {rate:>9}")
        total_steps += t["steps_this_run"]
    extra = []
    if r.get("n_max") is not None: extra.append(f"n_max {r['n_max']:.4f} n_min {r['n_min']:.4f}")
    if r.get("rd") is not None: extra.append(f"RD {r['rd']:.1f} %")
    if r.get("phi_peak_deg") is not None:
        extra.append(f"phi_peak {r['phi_peak_deg']:.2f} deg, sigma3 dev {100 * r['sigma3_max_dev']:.2f} %")
    if extra: print(f"{'':>4} {'':<16} {'':<8} -> " + ", ".join(extra))
first = min(j["create_time_ms"] for j in jobs)
last = max(j["end_time_ms"] for j in jobs)
ok = all(j["state"] == "succeeded" for j in jobs)
print(f"{name}: {'all succeeded' if ok else 'NOT all succeeded'}; {total_steps:,} steps; "
      f"{(last - first) / 1e3:.1f} s ({(last - first) / 6e4:.1f} min) from the first submit to the last end")
PY
}

run_case() {
  local name=$1 dir=$out/$1 nproc_
  nproc_=$(nproc)
  case $name in
    default)
      start_service "$dir" "${workers:-1}" "${threads:-$nproc_}"
      "$demctl" submit triaxial --rd 73 --sigma3 200 "${extra[@]}" | tail -1 > "$dir/id"
      "$demctl" watch "$(cat "$dir/id")" > "$dir/watch.log" 2>&1 || true ;;
    sweep)
      start_service "$dir" "${workers:-$nproc_}" "${threads:-1}"
      "$demctl" sweep triaxial --rd 73 --sigma3 100,200,300 "${extra[@]}" > "$dir/sweep.out"
      local id
      for id in $("$demctl" jobs --format json | python3 -c 'import json,sys; [print(j["id"]) for j in json.load(sys.stdin) if j["kind"] == "triaxial"]'); do
        "$demctl" watch "$id" > "$dir/watch-$id.log" 2>&1 || true
      done ;;
    quickstart)
      start_service "$dir" "${workers:-1}" "${threads:-$nproc_}"
      "$demctl" submit triaxial --rd 73 --sigma3 200 --elements 300 --growth-rate 2e-4 --snapshots 0,5,10,20 \
        "${extra[@]}" | tail -1 > "$dir/id"
      "$demctl" watch "$(cat "$dir/id")" > "$dir/watch.log" 2>&1 || true ;;
    *) echo "unknown case $name: allowed default, sweep, quickstart" >&2; exit 2 ;;
  esac
  report "$dir" "$name"
  stop_all
  if [[ $name == quickstart ]]; then
    local t0 t1
    t0=$(date +%s.%N)
    "$root/deploy/quickstart.sh" "$dir/quickstart" > "$dir/quickstart.log" 2>&1
    t1=$(date +%s.%N)
    python3 -c 'import sys; t = float(sys.argv[2]) - float(sys.argv[1]); print(f"deploy/quickstart.sh: {t:.1f} s ({t / 60:.1f} min) whole, build step included (already built)")' "$t0" "$t1"
  fi
}

IFS=, read -r -a list <<< "$cases"
for c in "${list[@]}"; do run_case "$c"; done
