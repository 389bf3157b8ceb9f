#!/usr/bin/env python3
"""Minimum and maximum porosities against angularity per element model (Salot et al. 2009, Fig. 12).

    bench/validation/porosity_table.py DIR [--elements N]

DIR holds one folder per porosity-bounds job (DIR/<run>/result.json), as validate_triaxial.sh's
fig12 case writes them. The ang = 0 run (a single sphere: every model's template at ang 0) is
written as ang 0 of every model, so that each model's curve starts there, as in the paper's figure.

Writes DIR/porosity_bounds.csv (model, ang, n_min, n_max, n_max - n_min, steps, wall_s, run) and
DIR/fig12.png (gnuplot): n_min and n_max against ang per model. Python 3 standard library only.
"""
import argparse
import csv
import os
import subprocess
import sys

from validation_runs import results


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dir", help="folder with one porosity-bounds result per subfolder (e.g. OUT/fig12)")
    ap.add_argument("--elements", help="element count, for the plot title only")
    args = ap.parse_args()

    runs = []
    for name, _, j in results(args.dir):
        if "n_min" not in j or "n_max" not in j:
            continue
        i = j["inputs"]
        runs.append({"run": name, "model": i["model"], "ang": float(i["ang"]),
                     "n_min": float(j["n_min"]), "n_max": float(j["n_max"]), "steps": j.get("steps", ""),
                     "wall_s": j.get("wall_time_s", "")})
    if not runs:
        sys.exit(f"porosity_table.py: no porosity-bounds result.json under {args.dir}/*/")

    models = sorted({r["model"] for r in runs if r["ang"] > 0.0})
    rows = []
    for r in runs:
        for model in (models if r["ang"] == 0.0 else [r["model"]]):
            rows.append(dict(r, model=model))
    rows.sort(key=lambda r: (r["model"], r["ang"]))

    table = os.path.join(args.dir, "porosity_bounds.csv")
    with open(table, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["model", "ang", "n_min", "n_max", "gap", "steps", "wall_s", "run"])
        for r in rows:
            w.writerow([r["model"], r["ang"], f"{r['n_min']:.4f}", f"{r['n_max']:.4f}",
                        f"{r['n_max'] - r['n_min']:.4f}", r["steps"], r["wall_s"], r["run"]])
    print(f"wrote {table}", file=sys.stderr)
    for r in rows:
        print(f"{r['model']:3} ang {r['ang']:4.2f}  n_min {r['n_min']:.4f}  n_max {r['n_max']:.4f}  "
              f"gap {r['n_max'] - r['n_min']:.4f}", file=sys.stderr)

    png = os.path.join(args.dir, "fig12.png")
    size = f" ({args.elements} elements)" if args.elements else ""
    plot = [f"set terminal pngcairo size 900,650 font ',10'; set output '{png}'",
            "set datafile separator ','; set grid; set key outside right; set termoption noenhanced",
            "set xlabel 'angularity ang'; set ylabel 'porosity'",
            f"set title 'Fig. 12: n_min and n_max against angularity, Ec 600 MPa, alpha 0.1, phi_mu 15 deg{size}'"]
    series = []
    for k, model in enumerate(models):
        cond = f"(strcol(1) eq '{model}')"
        for col, name, dash in ((3, "n_min", 1), (4, "n_max", 2)):
            series.append(f"'{table}' using 2:({cond} ? ${col} : NaN) "
                          f"with linespoints lc {k + 1} dt {dash} title '{model} {name}'")
    plot.append("plot " + ", ".join(series))
    try:
        subprocess.run(["gnuplot"], input="\n".join(plot), text=True, check=True)
        print(f"wrote {png}", file=sys.stderr)
    except (OSError, subprocess.CalledProcessError) as e:
        print(f"porosity_table.py: no plot ({e})", file=sys.stderr)


if __name__ == "__main__":
    main()
