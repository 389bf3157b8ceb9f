#!/usr/bin/env python3
"""Rotation coefficient C_r (Salot et al. 2009, eq. 10, Fig. 17) of a set of triaxial runs.

    bench/validation/rotation_coefficient.py DIR [--elements N]

DIR holds one folder per `demctl run triaxial` (DIR/<run>/result.json and samples.csv), as
validate_triaxial.sh's fig17 case writes them. For each run, |dtheta| is result.json's
`mean_rotation` [rad]: the mean over the elements of the angle of each element's net rotation
between the start of the shear (eps1 = 0) and its end (eps1 = 20 %), i.e. of q_ref^-1 q, in [0, pi]
(Simulation::mean_rotation). C_r = |dtheta| / |dtheta|_(ang = 0), the reference being the run at
ang = 0 (a single sphere for every model). The reference is also written as ang 0 of every other
model, so that each model's curve starts at C_r = 1.

The same ratio of the rotation paths, C_r_path, from result.json's `mean_rotation_path` (each
element's net rotation over every 1e-4 of eps1, summed: rotation back and forth counts, and it is
not bounded by pi), when every run has it (runs from before 2026-12-24's engine do not: empty).

Writes DIR/rotation_coefficient.csv (model, ang, mean_rotation_rad, C_r, mean_rotation_path_rad,
C_r_path, run) and DIR/fig17.png (gnuplot): C_r (and C_r_path, dashed) against ang per model, and
each run's mean rotation against eps1.
Python 3 standard library only.
"""
import argparse
import csv
import os
import subprocess
import sys

from validation_runs import results

# Inputs that differ between the runs of one C_r curve by design; every other input must match the
# reference's, or the ratio compares different conditions.
VARYING = {"model", "ang", "spheres_per_element", "n_min", "n_max", "out"}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dir", help="folder with one triaxial run per subfolder (e.g. OUT/fig17)")
    ap.add_argument("--elements", help="element count, for the plot title only")
    args = ap.parse_args()

    runs = []
    for name, run_dir, j in results(args.dir):
        if j.get("job") != "triaxial":
            continue
        i = j["inputs"]
        runs.append({"run": name, "model": i["model"], "ang": float(i["ang"]),
                     "rotation": float(j["mean_rotation"]), "eps1_end": float(j["final"]["eps1"]), "inputs": i,
                     "path": float(j["mean_rotation_path"]) if "mean_rotation_path" in j else None,
                     "samples": os.path.join(run_dir, j.get("samples_file", "samples.csv"))})
    if not runs:
        sys.exit(f"rotation_coefficient.py: no triaxial result.json under {args.dir}/*/")

    refs = [r for r in runs if r["ang"] == 0.0]
    if len(refs) != 1:
        sys.exit("rotation_coefficient.py: need exactly one ang = 0 run as the reference, found "
                 f"{len(refs)}: {', '.join(r['run'] for r in refs) or 'none'}")
    ref = refs[0]
    if ref["rotation"] <= 0.0:
        sys.exit(f"rotation_coefficient.py: the reference {ref['run']} has no rotation")

    for r in runs:
        diff = sorted(k for k in set(r["inputs"]) | set(ref["inputs"])
                      if k not in VARYING and r["inputs"].get(k) != ref["inputs"].get(k))
        if diff:
            sys.exit(f"rotation_coefficient.py: {r['run']} and the reference {ref['run']} differ in {', '.join(diff)}")
        if abs(r["eps1_end"] - 0.2) > 1e-3:
            print(f"rotation_coefficient.py: warning: {r['run']} ends at eps1 = {100 * r['eps1_end']:.2f} %, "
                  "not 20 %", file=sys.stderr)

    models = sorted({r["model"] for r in runs if r is not ref}) or [ref["model"]]
    with_path = all(r["path"] is not None for r in runs) and ref["path"] > 0.0
    if not with_path:
        print("rotation_coefficient.py: some runs have no mean_rotation_path (older engine): no C_r_path",
              file=sys.stderr)

    def row(m, r):
        path = (repr(r["path"]), repr(r["path"] / ref["path"])) if with_path else ("", "")
        return (m, r["ang"], repr(r["rotation"]), repr(r["rotation"] / ref["rotation"]),
                *path, r["run"])

    rows = []
    for m in models:
        rows.append(row(m, ref))
        for r in sorted((r for r in runs if r["model"] == m and r is not ref), key=lambda r: r["ang"]):
            rows.append(row(m, r))

    csv_path = os.path.join(args.dir, "rotation_coefficient.csv")
    with open(csv_path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["model", "ang", "mean_rotation_rad", "C_r", "mean_rotation_path_rad", "C_r_path", "run"])
        w.writerows(rows)
    print(f"wrote {csv_path}", file=sys.stderr)
    print(f"{'model':>5} {'ang':>5} {'|dtheta| [rad]':>15} {'C_r':>6} {'path [rad]':>11} {'C_r_path':>8}  run",
          file=sys.stderr)
    for m, a, rot, cr, path, crp, run in rows:
        path_text = f"{float(path):11.4f} {float(crp):8.3f}" if path else f"{'-':>11} {'-':>8}"
        print(f"{m:>5} {a:5.2f} {float(rot):15.4f} {float(cr):6.3f} {path_text}  {run}", file=sys.stderr)

    plot(args, csv_path, models, runs, ref, with_path)


def gp_str(s):
    return "'" + s.replace("'", "''") + "'"


def plot(args, csv_path, models, runs, ref, with_path):
    png = os.path.join(args.dir, "fig17.png")
    size = f" ({args.elements} elements)" if args.elements else ""
    i = ref["inputs"]
    title = (f"Rotation coefficient (eq. 10): RD {i['rd_percent']:g} %, sigma3 {i['sigma3_kPa']:g} kPa, "
             f"Ec {i['contact_modulus_MPa']:g} MPa, alpha {i['alpha']:g}, phi-mu {i['friction_deg']:g} deg{size}")
    g = [f"set terminal pngcairo size 1400,600 font ',10'; set output {gp_str(png)}",
         "set datafile separator ','",
         f"set multiplot layout 1,2 title {gp_str(title)}",
         "set xlabel 'ang'; set ylabel 'C_r = |dtheta| / |dtheta|_{ang=0}'; set grid",
         "set xrange [-0.05:1.5]; set yrange [0:1.05]; set key top right"]
    # Rows are grouped by model; gnuplot's filter on column 1 draws one curve per model.
    # One colour per model in both panels (the reference black); on the right, the dash type tells
    # the angularities of a model apart.
    palette = ["#9400d3", "#009e73", "#56b4e9", "#e69f00", "#e51e10"]
    colour = {m: palette[k % len(palette)] for k, m in enumerate(models)}
    curves_left = [f"{gp_str(csv_path)} using 2:(strcol(1) eq {gp_str(m)} ? $4 : NaN) with linespoints "
                   f"pt 7 lc rgb {gp_str(colour[m])} title {gp_str(m)}" for m in models]
    if with_path:
        curves_left += [f"{gp_str(csv_path)} using 2:(strcol(1) eq {gp_str(m)} ? $6 : NaN) with linespoints "
                        f"pt 6 dt 2 lc rgb {gp_str(colour[m])} title {gp_str(m + ' (path)')}" for m in models]
    g.append("plot " + ", ".join(curves_left))
    g += ["set xlabel 'eps1 [%]'; set ylabel 'mean net element rotation since eps1 = 0 [rad]'",
          "set autoscale; set xrange [0:*]; set autoscale xfixmax; set key top left"]
    curves = [ref] + sorted((r for r in runs if r is not ref), key=lambda r: (r["model"], r["ang"]))
    plots = []
    for r in curves:
        if not os.path.exists(r["samples"]):
            continue
        same = [c for c in curves if c["model"] == r["model"] and c is not ref]
        style = "lc rgb 'black' lw 2" if r is ref else \
            f"lc rgb {gp_str(colour.get(r['model'], 'gray'))} dt {same.index(r) % 5 + 1}"
        plots.append(f"{gp_str(r['samples'])} using ($3*100):12 with lines {style} title {gp_str(r['run'])}")
    g.append("plot " + ", ".join(plots))
    g.append("unset multiplot")
    subprocess.run(["gnuplot"], input="\n".join(g) + "\n", text=True, check=True)
    print(f"wrote {png}", file=sys.stderr)


if __name__ == "__main__":
    main()
