#!/usr/bin/env python3
"""Unload-reload moduli of triaxial runs with cycles, beside their initial modulus (Salot et al.
2009, section 5.3: "the moduli of the unloading/reloading cycles are numerically identical to the
initial modulus").

    bench/validation/cycle_modulus.py DIR

DIR holds one folder per triaxial run (DIR/<run>/result.json and samples.csv), as validate_triaxial.sh's
sec5 case writes them. A cycle is found in the samples themselves: the axial strain turns back at the
unloading point (eps1_u, q_u), reaches its lowest q at (eps1_m, q_m) and is reloaded until eps1 is back
at eps1_u (q_r). Its moduli are secants at constant sigma3 (d sigma1 = d q):
  E_unload = (q_u - q_m) / (eps1_u - eps1_m),  E_reload = (q_r - q_m) / (eps1_u - eps1_m).
Secants, not tangents: the unloading branch is stiff at its start and the reloading one curves, and
a secant over the whole branch is what a laboratory reads from a cycle. E0 is result.json's (the
tangent at the start, triaxial_analysis.hpp).

Writes DIR/cycle_moduli.csv (run, sigma3_kPa, rd_at_sigma3_percent, E0_MPa, cycle, eps1_unload,
q_unload_kPa, q_min_kPa, E_unload_MPa, E_reload_MPa, E_reload_over_E0) and prints it.
Python 3 standard library only.
"""
import argparse
import csv
import os
import sys

from validation_runs import results


def cycles_of(samples):
    """(eps1_u, q_u, eps1_m, q_m, q_r) per cycle, from rows of (eps1, q)."""
    found = []
    k, n = 1, len(samples)
    while k < n:
        if samples[k][0] < samples[k - 1][0]:  # eps1 turns back: the unloading point is k - 1
            eu, qu = samples[k - 1]
            m = k
            while m + 1 < n and samples[m + 1][0] <= samples[m][0]:
                m += 1
            # the lowest q of the cycle: the end of the unloading (the reversal of eps1)
            em, qm = samples[m]
            r = m + 1
            while r < n and samples[r][0] < eu:
                r += 1
            if r >= n:
                break
            # interpolate q at eps1 = eps1_u on the reloading branch
            (e0, q0), (e1, q1) = samples[r - 1], samples[r]
            qr = q0 + (q1 - q0) * (eu - e0) / (e1 - e0) if e1 > e0 else q1
            found.append((eu, qu, em, qm, qr))
            k = r + 1
        else:
            k += 1
    return found


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dir", help="folder with one triaxial run per subfolder (e.g. OUT/sec5)")
    args = ap.parse_args()
    rows = []
    for name, run_dir, j in results(args.dir):
        if j.get("job") != "triaxial":
            continue
        with open(os.path.join(run_dir, j.get("samples_file", "samples.csv"))) as f:
            samples = [(float(r["eps1"]), float(r["q"])) for r in csv.DictReader(f)]
        E0 = float(j["E0"])
        for c, (eu, qu, em, qm, qr) in enumerate(cycles_of(samples), 1):
            de = eu - em
            Eu, Er = (qu - qm) / de, (qr - qm) / de
            rows.append([name, j["sigma3_kPa"], f"{float(j['rd']):.2f}", f"{E0 / 1e6:.1f}", c,
                         f"{eu:.5f}", f"{qu / 1e3:.1f}", f"{qm / 1e3:.1f}", f"{Eu / 1e6:.1f}", f"{Er / 1e6:.1f}",
                         f"{Er / E0:.3f}"])
    if not rows:
        sys.exit(f"cycle_modulus.py: no triaxial run with an unload-reload cycle under {args.dir}/*/")
    out = os.path.join(args.dir, "cycle_moduli.csv")
    header = ["run", "sigma3_kPa", "rd_at_sigma3_percent", "E0_MPa", "cycle", "eps1_unload", "q_unload_kPa",
              "q_min_kPa", "E_unload_MPa", "E_reload_MPa", "E_reload_over_E0"]
    with open(out, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    print(",".join(header), file=sys.stderr)
    for r in rows:
        print(",".join(str(x) for x in r), file=sys.stderr)
    print(f"wrote {out}", file=sys.stderr)


if __name__ == "__main__":
    main()
