#!/usr/bin/env bash
# Validation of the triaxial protocol against the paper (issues 4 and 20), through the service (a
# dem-server and two dem-workers on loopback, the default) or with `demctl run` (--via run):
#   fig7-9   2R ang 1.4, sigma3 150 kPa, E_c 600 MPa, alpha 1.0, phi_mu 30 deg at RD 0, 50, 100 %
#            (do q, n and z converge at 20 % axial strain?)
#   ang      2R, RD 50 %, sigma3 110 kPa, E_c 600 MPa, alpha 0.1, phi_mu 15 deg at ang 0 and 1.0
#            (residual friction angles; paper about 20 and 28 deg)
#   fig15    1R/2R/3R/4R at ang 1.0, same material (ordering of the deviator)
#   fig17    2R/3R/4R at ang 0.2, 0.6, 1.0, 1.4 and one ang-0 reference (1R: a sphere for every
#            model), same material: the rotation coefficient C_r (eq. 10) by rotation_coefficient.py
#            to OUT/fig17/rotation_coefficient.csv and OUT/fig17/fig17.png. 3R and 4R are crossable
#            above ang = (sqrt3/2)(1 + 1.005/2) = 1.3012 at R_max/R_min 2, so they run at 1.3 (the
#            paper's own 3R value, Table 2) instead of 1.4.
#   fig12    the porosity bounds of the same shapes (ang 0, 0.2, 0.6, 1.0, 1.4 for 2R, 3R, 4R; E_c 600
#            MPa, alpha 0.1, phi_mu 15 deg) by porosity_table.py to OUT/fig12/porosity_bounds.csv and
#            OUT/fig12/fig12.png
#   sec5     the calibrated 3R model (Table 2: ang 1.3, alpha 0.1, E_c 800 MPa, phi_mu 19 deg) at RD 47 %,
#            sigma3 109 kPa, and its predictions at RD 73 %, sigma3 100, 200, 300 kPa with unload-reload
#            cycles at eps1 = 0.3 and 0.8 % (cycle_modulus.py: OUT/sec5/cycle_moduli.csv)
#   table3   the same RDs and sigma3 as sec5 with --rd-at sigma3 (sample jobs: the RD after the
#            compression to sigma3, Table 3's way), both ways by rd_table.py to OUT/table3/table3.csv
# ang, fig15 and fig17 share the runs they have in common (linked), and every case shares bounds.
# Through the service every triaxial job is submitted at once (demctl submit, without bounds: the
# server runs one porosity-bounds job per material and shares it, and one preparation per material
# and RD), the two workers (each --threads T) take them in turn, and each job's results are fetched
# with demctl results when it ends (the same samples and result.json as demctl run; tested in
# ServiceTest). The server's database and logs stay in OUT/service/. With --via run each material's
# porosity bounds are found once (run porosity-bounds) and given to its triaxial runs (--n-min
# --n-max). Curves go to OUT/<case>/samples.csv, a summary to OUT/summary.csv, plots to OUT/*.png
# (gnuplot).
#
# Usage: bench/validation/validate_triaxial.sh [--elements N] [--threads T] [--cases fig7-9,ang,fig15,fig17,fig12,sec5,table3]
#        [--build DIR] [--out DIR] [--growth-rate G] [--seed S] [--via service|run] [--workers W]
# (--seed is demctl's sample seed, default 1; runs already in OUT are reused, so give each seed its
# own --out.)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
elements=500 threads=1 cases=fig7-9,ang,fig15 build=$root/build out=$root/build/validation growth=5e-5 seed=1
via=service workers=2
while [[ $# -gt 0 ]]; do
  case $1 in
    --elements) elements=$2; shift 2 ;;
    --threads) threads=$2; shift 2 ;;
    --cases) cases=$2; shift 2 ;;
    --build) build=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    --growth-rate) growth=$2; shift 2 ;;
    --seed) seed=$2; shift 2 ;;
    --via) via=$2; shift 2 ;;
    --workers) workers=$2; shift 2 ;;
    *) echo "unknown argument $1: allowed --elements --threads --cases --build --out --growth-rate --seed --via --workers" >&2
       exit 2 ;;
  esac
done
[[ $via == service || $via == run ]] || { echo "--via $via: allowed service, run" >&2; exit 2; }
[[ $workers =~ ^[1-9][0-9]?$ ]] || { echo "--workers $workers: allowed 1..99" >&2; exit 2; }
demctl=$build/client/demctl
[[ -x $demctl ]] || { echo "no $demctl: build first (deploy/test.sh or cmake --build build)" >&2; exit 2; }
command -v gnuplot >/dev/null || { echo "gnuplot missing: apt-get install gnuplot-nox (deploy/bootstrap.sh does)" >&2; exit 2; }
mkdir -p "$out"
summary=$out/summary.csv
header=case,model,ang,alpha,phi_mu_deg,ec_MPa,sigma3_kPa,rd_target_percent,n_min,n_max,rd_percent,porosity0,q_end_kPa,n_end,z_end,phi_peak_deg,phi_c_deg,psi_deg,E0_MPa,nu0,I,sigma3_max_dev,wall_s
# mean_rotation_rad (result.json's mean_rotation) came later: a summary of an older run gets the
# column in its header, its older rows stay one field short (empty).
if [[ ! -f $summary ]]; then echo "$header,mean_rotation_rad" > "$summary"
elif [[ $(head -1 "$summary") == "$header" ]]; then sed -i '1s/$/,mean_rotation_rad/' "$summary"; fi

json() { python3 -c "import json,sys; j=json.load(open(sys.argv[1])); print(j$2)" "$1"; }

# The service: a dem-server on ephemeral loopback ports and the workers, stopped on every exit.
pids=()
# The workers first, and the server only once they have ended: a worker hands its job back (with
# its last checkpoint) to the server, which must still be there.
stop_service() {
  local worker_pids=("${pids[@]:1}")
  for p in "${worker_pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
  for p in "${worker_pids[@]}"; do wait "$p" 2>/dev/null || true; done
  if ((${#pids[@]} > 0)); then
    kill -TERM "${pids[0]}" 2>/dev/null || true
    wait "${pids[0]}" 2>/dev/null || true
  fi
}
# Every run on OUT appends its wall time to OUT/wall_time.log (start, end, seconds, exit status),
# so that a run stopped and resumed over several sittings still adds up to one wall time.
wall_log=$out/wall_time.log
t0=$SECONDS
t0_utc=$(date -u +%FT%TZ)
watch_pid=
on_exit() {
  local rc=$?
  printf '%s %s %d %d\n' "$t0_utc" "$(date -u +%FT%TZ)" "$((SECONDS - t0))" "$rc" >> "$wall_log"
  # a demctl watch of the job waited on when a signal came would outlive the script
  [[ -z $watch_pid ]] || kill "$watch_pid" 2>/dev/null || true
  [[ $via != service ]] || stop_service
}
trap on_exit EXIT
if [[ $via == service ]]; then
  for bin in "$build/server/dem-server" "$build/worker/dem-worker"; do
    [[ -x $bin ]] || { echo "no $bin: build first (deploy/test.sh or cmake --build build)" >&2; exit 2; }
  done
  # A TERM or INT to this script (not to its process group: a worker's second signal makes it exit
  # without handing its job back) stops each worker once, so that it checkpoints and hands its job
  # back: a later run on the same OUT resumes the jobs where they stopped.
  trap 'exit 143' TERM INT
  mkdir -p "$out/service"
  # shellcheck source=deploy/start_server.sh
  . "$root/deploy/start_server.sh"
  start_dem_server "$build/server/dem-server" "$out/service" || exit 1
  pids+=("$dem_server_pid")
  export DEMCTL_SERVER=$dem_server_address
  for w in $(seq "$workers"); do
    "$build/worker/dem-worker" --server "$dem_server_address" --threads "$threads" --name "validation-$w" \
      2> "$out/service/worker-$w.log" &
    pids+=($!)
  done
  echo "validation: dem-server at $dem_server_address (dashboard $dem_server_dashboard), $workers workers" >&2
fi
# Service, first pass: each run not in OUT yet is submitted (its job id kept in RUN/job_id) and
# listed in `pending`; the second pass, once they have ended and their results are fetched, writes
# the summary and the plots as --via run does.
pass=run
pending=()

# bounds NAME MATERIAL_FLAGS... : finds (or reuses) the porosity bounds of a material ("- -" through
# the service: its jobs are submitted without bounds and share the server's bounds job).
bounds() {
  local name=$1; shift
  if [[ $via == service ]]; then echo "- -"; return; fi
  local dir=$out/bounds-$name
  if [[ ! -f $dir/result.json ]]; then
    "$demctl" run porosity-bounds "$@" --elements "$elements" --threads "$threads" --growth-rate "$growth" \
      --seed "$seed" --out "$dir" >&2
  fi
  echo "$(json "$dir/result.json" "['n_min']") $(json "$dir/result.json" "['n_max']")"
}

# job KIND CASE NAME RD SIGMA3 NMIN NMAX FLAGS...: one triaxial or sample job in OUT/CASE/NAME (through
# the service submitted in the first pass; with --via run run at once). Returns 1 in the submit pass.
job() {
  local kind=$1 case=$2 name=$3 rd=$4 sigma3=$5 nmin=$6 nmax=$7; shift 7
  local dir=$out/$case/$name
  local flags=("$@" --elements "$elements" --growth-rate "$growth" --seed "$seed" --rd "$rd" --sigma3 "$sigma3")
  [[ $nmin == - ]] || flags+=(--n-min "$nmin" --n-max "$nmax")
  if [[ $pass == submit ]]; then
    if [[ ! -f $dir/result.json ]]; then
      mkdir -p "$dir"
      [[ -f $dir/job_id ]] || "$demctl" submit "$kind" "${flags[@]}" | tail -1 > "$dir/job_id"
      pending+=("$dir")
    fi
    return 1
  fi
  if [[ ! -f $dir/result.json ]]; then
    "$demctl" run "$kind" "${flags[@]}" --threads "$threads" --out "$dir" >&2
  fi
}

# triaxial CASE NAME RD SIGMA3 NMIN NMAX MATERIAL_FLAGS...: a triaxial job and its summary row
triaxial() {
  local case=$1 rd=$3 sigma3=$4 dir=$out/$1/$2
  job triaxial "$@" || return 0
  python3 - "$dir/result.json" "$case" "$rd" "$sigma3" "$summary" <<'PY'
import json, sys
j = json.load(open(sys.argv[1])); i = j["inputs"]
row = (",".join(str(x) for x in [sys.argv[2], i["model"], i["ang"], i["alpha"], i["friction_deg"], i["contact_modulus_MPa"],
      sys.argv[4], sys.argv[3], j["n_min"], j["n_max"], j["rd"], j["porosity"], j["final"]["q_kPa"], j["final"]["porosity"],
      j["final"]["coordination"], j["phi_peak_deg"], j["phi_c_deg"], j["psi_deg"], j["E0"] / 1e6, j["nu0"],
      j["inertial_number"], j["sigma3_max_dev"], j["wall_time_s"], j["mean_rotation"]]))
# one row per run: a later pass on the same OUT replaces the run's row (its first 8 fields name it)
lines = open(sys.argv[5]).read().splitlines()
key = row.split(",")[:8]
lines = [lines[0]] + [l for l in lines[1:] if l.split(",")[:8] != key] + [row]
open(sys.argv[5], "w").write("\n".join(lines) + "\n")
PY
}

# plot CASE TITLE: q, eps_v, n and z against eps1 for every run of a case.
plot() {
  [[ $pass == submit ]] && return
  local case=$1 title=$2 dir=$out/$1
  local runs=("$dir"/*/samples.csv)
  local cols=("8:q [kPa]:/1e3" "5:eps_v [%] (dilation > 0):*100" "10:porosity n:*1" "11:coordination z:*1")
  {
    echo "set terminal pngcairo size 1400,1000 font ',10'; set output '$out/$case.png'"
    echo "set datafile separator ','; set key autotitle columnhead; set multiplot layout 2,2 title '$title ($elements elements)'"
    for c in "${cols[@]}"; do
      IFS=: read -r col label scale <<< "$c"
      echo "set xlabel 'eps1 [%]'; set ylabel '$label'; set grid"
      local p="plot "
      for f in "${runs[@]}"; do
        p+="'$f' using (\$3*100):(\$$col$scale) with lines title '$(basename "$(dirname "$f")")', "
      done
      echo "${p%, }"
    done
    echo "unset multiplot"
  } | gnuplot
  echo "wrote $out/$case.png" >&2
}

# shape CASE MODEL ANG: one triaxial run of MODEL at ANG, RD 50 %, sigma3 110 kPa, E_c 600 MPa,
# alpha 0.1, phi_mu 15 deg, in OUT/CASE/MODEL-angANG. The bounds run is named by model, ang and
# material only, so every case with the same shape shares it (fig15's 2R ang 1.0 is fig17's).
# The cases ang, fig15 and fig17 run some of the same tests (fig15's four are fig17's, ang's two are
# fig15's): a run another of them already has (or has submitted) is linked, not run again.
shape() {
  local case=$1 model=$2 a=$3
  local m=(--model "$model" --ang "$a" --ec 600 --alpha 0.1 --phi 15)
  read -r nmin nmax <<< "$(bounds "$model-ang$a-a0.1-phi15" "${m[@]}")"
  share_run "$case" "$model-ang$a" ang fig15 fig17
  triaxial "$case" "$model-ang$a" 50 110 "$nmin" "$nmax" "${m[@]}"
}

# current RESULT_JSON: has the run every field a case reads (mean_rotation_path, which fig17's C_r_path
# needs in every run, came last)?
current() { python3 -c "import json,sys; sys.exit('mean_rotation_path' not in json.load(open(sys.argv[1])))" "$1"; }

# share_run CASE NAME OTHER...: links OUT/CASE/NAME to the first OTHER case's run of that name that
# has a current result or a submitted job, unless CASE has its own. A link to a run older than
# `current` is dropped, so that CASE runs it anew (the other case keeps its run).
share_run() {
  local case=$1 name=$2; shift 2
  local dir=$out/$case/$name
  if [[ -L $dir && -f $dir/result.json ]] && ! current "$dir/result.json"; then
    echo "$case/$name: the linked run $(readlink "$dir") has no mean_rotation_path: run anew" >&2
    rm "$dir"
  fi
  [[ -e $dir ]] && return
  for other in "$@"; do
    [[ $other == "$case" ]] && continue
    if [[ -f $out/$other/$name/result.json ]] && current "$out/$other/$name/result.json" ||
       [[ ! -f $out/$other/$name/result.json && -f $out/$other/$name/job_id ]]; then
      mkdir -p "$out/$case"
      ln -s "../$other/$name" "$out/$case/$name"
      echo "$case/$name: the same run as $other/$name (linked)" >&2
      return
    fi
  done
}

# porosity_bounds CASE NAME MATERIAL_FLAGS...: one porosity-bounds job of its own (Figs. 10-12), in
# OUT/CASE/NAME (through the service a job of its own, which the server's bounds cache then gives to
# the triaxial jobs of the same material; with --via run the bounds run that shape shares).
porosity_bounds() {
  local case=$1 name=$2; shift 2
  local dir=$out/$case/$name
  if [[ $via == run ]]; then
    bounds "$name" "$@" > /dev/null
    [[ -e $dir ]] || { mkdir -p "$out/$case"; ln -s "../bounds-$name" "$dir"; }
    return
  fi
  if [[ $pass == submit && ! -f $dir/result.json ]]; then
    mkdir -p "$dir"
    [[ -f $dir/job_id ]] || "$demctl" submit porosity-bounds "$@" --elements "$elements" --growth-rate "$growth" \
      --seed "$seed" | tail -1 > "$dir/job_id"
    pending+=("$dir")
  fi
}

# The element shapes of Figs. 12 and 17: 2R, 3R, 4R at ang 0.2, 0.6, 1.0, 1.4 (3R and 4R at 1.3, see
# the file comment) and ang 0 (a sphere, one run for every model). Prints "MODEL ANG" lines.
shapes_by_model() {
  echo "1R 0"
  for model in 2R 3R 4R; do
    for a in 0.2 0.6 1.0 1.4; do
      if [[ $a == 1.4 && $model != 2R ]]; then
        echo "$model at ang 1.3 instead of 1.4: crossable above ang 1.3012 (R_max/R_min 2);" \
          "1.3 is the paper's own 3R value (Table 2)" >&2
        a=1.3
      fi
      echo "$model $a"
    done
  done
}

# models CASE MODEL...: each model at ang 1.0 (1R at ang 0) with shape. (ang 0 as 1R: a 2R template
# at ang 0 is one sphere anyway, since templates keep only distinct spheres; 1R names it plainly and
# shares the bounds run.)
models() {
  local case=$1; shift
  for model in "$@"; do
    if [[ $model == 1R ]]; then shape "$case" 1R 0; else shape "$case" "$model" 1.0; fi
  done
}

# The paper's calibrated 3R model (Table 2), run by sec5 and table3 (the same bounds run).
table2_3r=(--model 3R --ang 1.3 --ec 800 --alpha 0.1 --phi 19)
table2_3r_bounds=3R-ang1.3-a0.1-phi19-ec800

IFS=, read -r -a wanted <<< "$cases"
run_cases() {
for c in "${wanted[@]}"; do
  case $c in
    fig7-9)
      m=(--model 2R --ang 1.4 --ec 600 --alpha 1.0 --phi 30)
      read -r nmin nmax <<< "$(bounds 2R-ang1.4-a1.0-phi30 "${m[@]}")"
      for rd in 0 50 100; do triaxial fig7-9 "RD$rd" "$rd" 150 "$nmin" "$nmax" "${m[@]}"; done
      plot fig7-9 "2R ang 1.4, sigma3 150 kPa, Ec 600 MPa, alpha 1.0, phi_mu 30 deg" ;;
    ang)
      models ang 1R 2R
      plot ang "2R RD 50 %, sigma3 110 kPa, Ec 600 MPa, alpha 0.1, phi_mu 15 deg" ;;
    fig15)
      models fig15 1R 2R 3R 4R
      plot fig15 "RD 50 %, sigma3 110 kPa, ang 1.0, Ec 600 MPa, alpha 0.1, phi_mu 15 deg" ;;
    fig17)
      while read -r model a; do shape fig17 "$model" "$a"; done < <(shapes_by_model)
      [[ $pass == submit ]] || python3 "$here/rotation_coefficient.py" "$out/fig17" --elements "$elements" ;;
    fig12)
      while read -r model a; do
        porosity_bounds fig12 "$model-ang$a-a0.1-phi15" --model "$model" --ang "$a" --ec 600 --alpha 0.1 --phi 15
      done < <(shapes_by_model)
      [[ $pass == submit ]] || python3 "$here/porosity_table.py" "$out/fig12" --elements "$elements" ;;
    sec5)
      # Section 5: the calibrated 3R model (Table 2) on the calibration test (RD 47 %, 109 kPa) and its
      # predictions at RD 73 % (100, 200, 300 kPa) with two unload-reload cycles below 1 % (Fig. 22).
      # --rd-at prepared (the default): the paper's RDs rise with sigma3 from one preparation
      # (Table 3), which is what one shared preparation per RD does.
      m=("${table2_3r[@]}")
      read -r nmin nmax <<< "$(bounds "$table2_3r_bounds" "${m[@]}")"
      triaxial sec5 RD47-s109 47 109 "$nmin" "$nmax" "${m[@]}"
      for s3 in 100 200 300; do
        triaxial sec5 "RD73-s$s3" 73 "$s3" "$nmin" "$nmax" "${m[@]}" --cycles 0.3,0.8
      done
      plot sec5 "3R ang 1.3, Ec 800 MPa, alpha 0.1, phi_mu 19 deg (Table 2)"
      [[ $pass == submit ]] || python3 "$here/cycle_modulus.py" "$out/sec5" ;;
    table3)
      # Table 3 the other way: the same model, RDs and sigma3 as sec5, each a sample job with --rd-at
      # sigma3 (prepared again at corrected targets until the RD after the compression to sigma3 is
      # within 0.5 point). Its attempt 1 is sec5's --rd-at prepared sample, bit for bit, so
      # rd_table.py shows both ways from these four jobs alone (OUT/table3/table3.csv).
      m=("${table2_3r[@]}")
      read -r nmin nmax <<< "$(bounds "$table2_3r_bounds" "${m[@]}")"
      job sample table3 RD47-s109 47 109 "$nmin" "$nmax" "${m[@]}" --rd-at sigma3 || true
      for s3 in 100 200 300; do
        job sample table3 "RD73-s$s3" 73 "$s3" "$nmin" "$nmax" "${m[@]}" --rd-at sigma3 || true
      done
      [[ $pass == submit ]] || python3 "$here/rd_table.py" "$out/table3" ;;
    *) echo "unknown case $c: allowed fig7-9, ang, fig15, fig17, fig12, sec5, table3" >&2; exit 2 ;;
  esac
done
}

if [[ $via == service ]]; then
  pass=submit
  run_cases
  echo "validation: ${#pending[@]} jobs submitted; waiting for them" >&2
  for dir in "${pending[@]}"; do
    id=$(cat "$dir/job_id")
    # in the background, so that a signal to the script is handled at once (not after the watch)
    "$demctl" watch "$id" > "$dir/watch.jsonl" &
    watch_pid=$!
    wait "$watch_pid" || { echo "validation: job $id ($dir) did not succeed" >&2; exit 1; }
    watch_pid=
    # result.json last (its presence marks a finished run); a porosity-bounds job has no samples
    "$demctl" results "$id" --format json --out "$dir/result.json.part"
    [[ $(json "$dir/result.json.part" "['job']") != triaxial ]] ||
      "$demctl" results "$id" --format csv --out "$dir/samples.csv"
    mv "$dir/result.json.part" "$dir/result.json"
    echo "validation: job $id done: $dir ($((SECONDS - t0)) s)" >&2
  done
  pass=run
fi
run_cases
earlier_runs=0 earlier_s=0
if [[ -f $wall_log ]]; then
  earlier_runs=$(wc -l < "$wall_log")
  earlier_s=$(awk '{s += $3} END {print s + 0}' "$wall_log")
fi
echo "validation: $((SECONDS - t0)) s of wall time in this run, $((earlier_s + SECONDS - t0)) s over" \
  "the $((earlier_runs + 1)) runs on $out (earlier ones in $wall_log)" >&2
echo "summary: $summary" >&2
column -s, -t < "$summary" >&2 || cat "$summary" >&2
