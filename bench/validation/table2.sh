#!/usr/bin/env bash
# The paper's Table 2 porosity bounds (issue 3), with `demctl run porosity-bounds` (REFD, paper 2.3):
#   2r   2R ang 1.4, alpha 0.1, E_c 1100 MPa, phi_mu 25 deg   (paper: n_max 0.504, n_min 0.427)
#   3r   3R ang 1.3, alpha 0.1, E_c  800 MPa, phi_mu 19 deg   (paper: n_max 0.550, n_min 0.479)
# at 8,000 elements, R_max/R_min 2, rho 2650 kg/m^3. Prints, per case and size, ours beside the
# paper's, the REFD path (phi_mu, n, z at each stable state), the time steps and the wall time, and
# writes OUT/summary.csv. A run whose OUT/<case>-<elements>/result.json exists is not run again
# (delete it to rerun). With --parallel the cases run at the same time, each on --threads threads (on
# 2 cores: 1 each, which does more work per second than one case after the other on 2 threads).
# With several sizes (--elements 1000,2000,4000,8000) it also fits n = n_inf + c N^(-1/3) (a loose
# layer along the walls whose volume share falls as the box side, ~N^(1/3), grows) and prints n_inf,
# the porosity of a sample without walls.
# sigma0 defaults to 100 kPa (demctl's own default is 1 kPa): the frictionless stage's stabilisation
# takes more time steps the lower sigma0 (README section 6, "Table 2 porosity bounds"): 8,000 3R
# elements at 100 kPa ~20 min on one thread, at 30 kPa ~45 min, at 10 kPa not yet stable after 90 min
# (all measured before the stiffness cap; with it, any sigma0 below E_c / 1e4 prepares in the steps
# E_c / sigma0 = 1e4 takes, and --sigma0 1 runs as fast as 80-110 kPa did).
#
# Usage: bench/validation/table2.sh [--elements N[,N...]] [--threads T] [--sigma0 KPA] [--growth-rate G]
#        [--damping D] [--preparation-damping D] [--frictionless-damping D] [--fire-time-step F]
#        [--max-stiffness-ratio K] [--seed S] [--cases 2r,3r]
#        [--parallel] [--build DIR] [--out DIR]
# --damping D runs the whole job at Cundall local damping D (demctl's --damping and
# --preparation-damping; without it demctl's defaults: 0.05 while preparing); --preparation-damping,
# --frictionless-damping, --fire-time-step and --max-stiffness-ratio are demctl's (defaults 0.05,
# 0.05, 2 and 1e4). Runs with other settings belong in
# another --out (a case and size already there is not run again).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
elements=8000 threads=1 sigma0=100 growth=2e-5 seed=1 cases=2r,3r parallel=0
prep=()
build=$root/build out=$root/build/table2
while [[ $# -gt 0 ]]; do
  case $1 in
    --elements) elements=$2; shift 2 ;;
    --threads) threads=$2; shift 2 ;;
    --sigma0) sigma0=$2; shift 2 ;;
    --growth-rate) growth=$2; shift 2 ;;
    --damping) prep+=(--damping "$2" --preparation-damping "$2"); shift 2 ;;
    --preparation-damping|--frictionless-damping|--fire-time-step|--max-stiffness-ratio) prep+=("$1" "$2"); shift 2 ;;
    --seed) seed=$2; shift 2 ;;
    --cases) cases=$2; shift 2 ;;
    --parallel) parallel=1; shift ;;
    --build) build=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    *) echo "unknown argument $1: allowed --elements --threads --sigma0 --growth-rate --damping --preparation-damping --frictionless-damping --fire-time-step --max-stiffness-ratio --seed --cases --parallel --build --out" >&2
       exit 2 ;;
  esac
done
demctl=$build/client/demctl
[[ -x $demctl ]] || { echo "no $demctl: build first (deploy/test.sh or cmake --build build)" >&2; exit 2; }
mkdir -p "$out"

# The material flags and the paper's n_max, n_min of a case.
material() {
  case $1 in
    2r) echo "--model 2R --ang 1.4 --alpha 0.1 --ec 1100 --phi 25" ;;
    3r) echo "--model 3R --ang 1.3 --alpha 0.1 --ec 800 --phi 19" ;;
    *) echo "unknown case $1: allowed 2r, 3r" >&2; return 2 ;;
  esac
}
paper() { case $1 in 2r) echo "0.504 0.427" ;; 3r) echo "0.550 0.479" ;; esac; }

# run_case CASE: its runs, one size after the other, largest first.
run_case() {
  local c=$1 flags n dir
  flags=$(material "$c")
  for n in "${sizes[@]}"; do
    dir=$out/$c-$n
    [[ -f $dir/result.json ]] && continue
    mkdir -p "$dir"
    # shellcheck disable=SC2086  # flags is a list of words
    "$demctl" run porosity-bounds $flags --elements "$n" --sigma0 "$sigma0" --growth-rate "$growth" \
      "${prep[@]}" --seed "$seed" --threads "$threads" --out "$dir" 2> "$dir/progress.log"
  done
}

IFS=, read -r -a list <<< "$cases"
IFS=, read -r -a sizes <<< "$elements"
for c in "${list[@]}"; do material "$c" > /dev/null; done
for n in "${sizes[@]}"; do
  [[ $n =~ ^[0-9]+$ && $n -ge 1 ]] || { echo "--elements $n: allowed a list of positive integers" >&2; exit 2; }
done
mapfile -t sizes < <(printf '%s\n' "${sizes[@]}" | sort -rn)
pids=()
for c in "${list[@]}"; do
  if [[ $parallel == 1 ]]; then run_case "$c" & pids+=($!); else run_case "$c"; fi
done
for p in "${pids[@]}"; do wait "$p"; done

summary=$out/summary.csv
echo "case,elements,sigma0_kPa,growth_rate_per_step,preparation_damping,seed,threads,n_max,n_min,paper_n_max,paper_n_min,steps,wall_time_s" > "$summary"
for c in "${list[@]}"; do
  read -r pmax pmin <<< "$(paper "$c")"
  for n in "${sizes[@]}"; do
    python3 - "$out/$c-$n/result.json" "$c" "$pmax" "$pmin" "$summary" <<'PY'
import json, sys
path, case, pmax, pmin, summary = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4]), sys.argv[5]
j = json.load(open(path)); i = j["inputs"]
print(f"== {case}: {i['model']} ang {i['ang']}, alpha {i['alpha']}, E_c {i['contact_modulus_MPa']:g} MPa, "
      f"phi_mu {i['friction_deg']:g} deg, {i['elements']} elements, sigma0 {i['sigma0_kPa']:g} kPa, "
      f"growth rate {i['growth_rate_per_step']:g}/step, damping {i.get('preparation_damping', i['local_damping']):g} while preparing, seed {i['seed']}, {i['threads']} thread(s)")
print(f"   n_max {j['n_max']:.4f} (paper {pmax:.3f}, {j['n_max'] - pmax:+.4f})   "
      f"n_min {j['n_min']:.4f} (paper {pmin:.3f}, {j['n_min'] - pmin:+.4f})")
print(f"   {j['steps']} time steps, wall time {j['wall_time_s']:.0f} s ({j['wall_time_s'] / 3600:.2f} h)")
print("   REFD path: phi_mu [deg]   n        z      step")
for p in j["refd_path"]:
    print(f"              {p['friction_deg']:6.2f}     {p['porosity']:.4f}  {p['coordination']:.2f}  {p['step']}")
with open(summary, "a") as f:
    f.write(",".join(str(x) for x in [case, i["elements"], i["sigma0_kPa"], i["growth_rate_per_step"],
                                      i.get("preparation_damping", i["local_damping"]), i["seed"], i["threads"],
                                      j["n_max"], j["n_min"], pmax, pmin, j["steps"],
                                      j["wall_time_s"]]) + "\n")
PY
  done
done
if [[ ${#sizes[@]} -ge 2 ]]; then
  python3 - "$summary" <<'PY'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
print("== finite size: least-squares fit n = n_inf + c N^(-1/3) over the sizes run")
for case in dict.fromkeys(r["case"] for r in rows):
    rs = [r for r in rows if r["case"] == case]
    x = [int(r["elements"]) ** (-1.0 / 3.0) for r in rs]
    for key in ("n_max", "n_min"):
        y = [float(r[key]) for r in rs]
        m = len(x); mx = sum(x) / m; my = sum(y) / m
        c = sum((a - mx) * (b - my) for a, b in zip(x, y)) / sum((a - mx) ** 2 for a in x)
        ninf = my - c * mx
        paper = float(rs[0]["paper_" + key])
        sizes = ", ".join(f"{r['elements']}: {float(r[key]):.4f}" for r in rs)
        print(f"   {case} {key}: {sizes} -> n_inf {ninf:.4f} (c {c:.3f}; paper {paper:.3f}, {ninf - paper:+.4f})")
PY
fi
echo "summary: $summary"
