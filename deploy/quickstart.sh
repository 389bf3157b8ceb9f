#!/usr/bin/env bash
# The main job end to end on one machine: installs what is missing, builds, starts a dem-server on the
# embedded SQLite default (a database file in the work folder) and one dem-worker, submits
#   demctl submit triaxial --rd 73 --sigma3 200 --watch
# on a small sample (QUICKSTART_ELEMENTS elements, default 300: under 2 minutes on 2 cores once built;
# bench/paper_scale.sh times the paper's 8,000), waits for the result, writes its samples.csv, result.json, a q-eps1 / eps_v-eps1
# plot (demctl plot) and VTK snapshots at eps1 = 0, 5, 10, 20 % for ParaView, and stops the server and
# the worker. While it runs, the dashboard URL it prints shows the job live in a browser.
#
# Usage: deploy/quickstart.sh [WORK_DIR]   (default build/quickstart)
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
work=${1:-$root/build/quickstart}
elements=${QUICKSTART_ELEMENTS:-300}

deploy/bootstrap.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release > /dev/null
cmake --build build -j"$(nproc)" --target dem-server dem-worker demctl

mkdir -p "$work"
bin=$root/build
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
  for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done
}
trap cleanup EXIT

# The server on ephemeral loopback ports.
# shellcheck source=deploy/start_server.sh
. "$root/deploy/start_server.sh"
start_dem_server "$bin/server/dem-server" "$work" || { echo "quickstart: no server" >&2; exit 1; }
pids+=("$dem_server_pid")
address=$dem_server_address
export DEMCTL_SERVER=$address
dashboard=$dem_server_dashboard
echo "quickstart: dem-server at $address (db $work/demservice.db); dashboard: $dashboard"

"$bin/worker/dem-worker" --server "$address" --threads "$(nproc)" 2> "$work/worker.log" &
pids+=($!)

# Material flags: the paper's Ticino 3R defaults; a faster REFD growth for the small sample.
"$bin/client/demctl" submit triaxial --rd 73 --sigma3 200 --elements "$elements" --growth-rate 2e-4 \
  --snapshots 0,5,10,20 --watch | tee "$work/submit.out"
id=$(tail -1 "$work/submit.out")
"$bin/client/demctl" results "$id" --format csv --out "$work/samples.csv"
"$bin/client/demctl" results "$id" --format json --out "$work/result.json"
"$bin/client/demctl" results "$id" --snapshots "$work/snapshots"
"$bin/client/demctl" show "$id"
"$bin/client/demctl" plot "$id" --out "$work/triaxial.png" --force
echo "quickstart: wrote $work/samples.csv, $work/result.json, $work/triaxial.png and $work/snapshots/snapshots.pvd"
