#!/usr/bin/env bash
# The REFD preparation measured against its knobs (issue 18, part 2): n_max, n_min, time steps and
# wall time of `demctl run porosity-bounds` for every combination of sigma0, growth rate and
# preparation damping given, at each size and for each Table 2 case. Each combination is one
# bench/validation/table2.sh run into OUT/s<sigma0>-g<growth>-d<damping>/ (kept: rerunning skips what
# is there), and every combination in OUT is printed as one markdown table, with the paper's values.
#
# Usage: bench/validation/preparation_table.sh [--elements 1000,2000] [--cases 2r,3r]
#        [--sigma0 1,10,100] [--growth-rates 2e-5,5e-6] [--preparation-dampings 0.05,0.2]
#        [--seed S] [--build DIR] [--out DIR]
# The cases run at the same time, one thread each (table2.sh --parallel --threads 1). Not a test:
# on 2 cores the default grid takes about 40 minutes.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
elements=1000,2000 cases=2r,3r sigma0s=1,10,100 growths=2e-5,5e-6 dampings=0.05,0.2 seed=1
build=$root/build out=$root/build/preparation-table
while [[ $# -gt 0 ]]; do
  case $1 in
    --elements) elements=$2; shift 2 ;;
    --cases) cases=$2; shift 2 ;;
    --sigma0) sigma0s=$2; shift 2 ;;
    --growth-rates) growths=$2; shift 2 ;;
    --preparation-dampings) dampings=$2; shift 2 ;;
    --seed) seed=$2; shift 2 ;;
    --build) build=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    *) echo "unknown argument $1: allowed --elements --cases --sigma0 --growth-rates --preparation-dampings --seed --build --out" >&2
       exit 2 ;;
  esac
done
IFS=, read -r -a s_list <<< "$sigma0s"
IFS=, read -r -a g_list <<< "$growths"
IFS=, read -r -a d_list <<< "$dampings"
mkdir -p "$out"
for s in "${s_list[@]}"; do
  for g in "${g_list[@]}"; do
    for d in "${d_list[@]}"; do
      dir=$out/s$s-g$g-d$d
      echo "== sigma0 $s kPa, growth rate $g per step, preparation damping $d" >&2
      "$here/table2.sh" --elements "$elements" --cases "$cases" --sigma0 "$s" --growth-rate "$g" \
        --preparation-damping "$d" --frictionless-damping "$d" --seed "$seed" --parallel --threads 1 \
        --build "$build" --out "$dir" > "$dir.log"
    done
  done
done

# Every combination in OUT, this call's and earlier ones' (a grid can be run in parts).
python3 - "$out" <<'PY'
import csv, glob, sys
rows = []
for f in sorted(glob.glob(f"{sys.argv[1]}/s*-g*-d*/summary.csv")):
    rows += list(csv.DictReader(open(f)))
rows.sort(key=lambda r: (r["case"], int(r["elements"]), float(r["sigma0_kPa"]), -float(r["growth_rate_per_step"]),
                         float(r["preparation_damping"])))
print("| case | elements | σ0 [kPa] | growth [1/step] | prep. damping | n_max (paper) | n_min (paper) | steps | wall [s] |")
print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
for r in rows:
    print(f"| {r['case']} | {int(r['elements']):,} | {float(r['sigma0_kPa']):g} | {float(r['growth_rate_per_step']):g} | "
          f"{float(r['preparation_damping']):g} | {float(r['n_max']):.4f} ({float(r['paper_n_max']):.3f}) | "
          f"{float(r['n_min']):.4f} ({float(r['paper_n_min']):.3f}) | {int(r['steps']):,} | {float(r['wall_time_s']):.0f} |")
PY
