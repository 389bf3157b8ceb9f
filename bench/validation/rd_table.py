#!/usr/bin/env python3
"""The paper's Table 3 both ways (issue 20, part 3), from the `table3` case's sample jobs.

Each run in DIR (DIR/<run>/result.json) is a `sample` job with --rd-at sigma3. Its rd_attempts list
every preparation (target RD, RD as prepared at sigma0, RD after the compression to sigma3); attempt
1 prepares at the target itself, so it is the --rd-at prepared sample. Writes DIR/table3.csv and
prints a markdown table, the paper's Table 3 (numerical RD at sigma3) beside both ways.

Usage: bench/validation/rd_table.py DIR
"""
import csv
import glob
import json
import os
import sys

# Table 3 of the paper: (target RD %, sigma3 kPa) -> numerical RD at sigma3 [%]
PAPER = {(47.0, 109.0): 47.0, (73.0, 100.0): 72.0, (73.0, 200.0): 75.0, (73.0, 300.0): 76.0}
# issue 20, part 3: --rd-at sigma3 lands within this many points of the target
ALLOWED_POINTS = 1.0


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    folder = sys.argv[1]
    rows = []
    for path in sorted(glob.glob(os.path.join(folder, "*", "result.json"))):
        j = json.load(open(path))
        i = j["inputs"]
        if j.get("job") != "sample" or i.get("rd_at") != "sigma3":
            sys.exit(f"{path}: not a sample job with --rd-at sigma3 (job {j.get('job')}, rd_at {i.get('rd_at')})")
        attempts = j["rd_attempts"]
        target, sigma3 = float(i["rd_percent"]), float(i["sigma3_kPa"])
        rows.append({
            "run": os.path.basename(os.path.dirname(path)),
            "model": i["model"], "elements": i["elements"],
            "rd_target_percent": target, "sigma3_kPa": sigma3,
            "paper_rd_at_sigma3_percent": PAPER.get((target, sigma3), ""),
            "prepared_rd_at_sigma0_percent": attempts[0]["rd_prepared_percent"],
            "prepared_rd_at_sigma3_percent": attempts[0]["rd_at_sigma3_percent"],
            "attempts": len(attempts),
            "attempt_targets_to_rd_at_sigma3": "; ".join(
                f"{a['target_rd_percent']:.2f} → {a['rd_at_sigma3_percent']:.2f}" for a in attempts),
            "rd_at_sigma3_percent": j["rd_at_sigma3_percent"],
            "rd_prepared_percent": j["rd_prepared_percent"],
            "miss_points": j["rd_at_sigma3_percent"] - target,
            "n_min": j["n_min"], "n_max": j["n_max"], "wall_time_s": j["wall_time_s"],
            "warnings": " | ".join(j.get("warnings", [])),
        })
    if not rows:
        sys.exit(f"{folder}: no */result.json")
    rows.sort(key=lambda r: (r["rd_target_percent"], r["sigma3_kPa"]))
    out = os.path.join(folder, "table3.csv")
    with open(out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print("| RD, σ3 | paper (Table 3, at σ3) | `--rd-at prepared`: RD at σ0 → at σ3 |"
          " `--rd-at sigma3`: attempts, target RD → RD at σ3 | RD at σ3 reached (at σ0) |")
    print("| --- | --- | --- | --- | --- |")
    for r in rows:
        paper = r["paper_rd_at_sigma3_percent"]
        print(f"| {r['rd_target_percent']:g} %, {r['sigma3_kPa']:g} kPa | {paper if paper == '' else f'{paper:g} %'} |"
              f" {r['prepared_rd_at_sigma0_percent']:.2f} → **{r['prepared_rd_at_sigma3_percent']:.2f} %** |"
              f" {r['attempts']}: {r['attempt_targets_to_rd_at_sigma3'].replace('; ', ', ')} |"
              f" **{r['rd_at_sigma3_percent']:.2f} %** ({r['rd_prepared_percent']:.2f} %) |")
    worst = max(abs(r["miss_points"]) for r in rows)
    verdict = "within" if worst <= ALLOWED_POINTS else "NOT within"
    print(f"largest miss of --rd-at sigma3: {worst:.2f} points, {verdict} the ±{ALLOWED_POINTS:g} allowed", file=sys.stderr)
    print(f"wrote {out}", file=sys.stderr)


if __name__ == "__main__":
    main()
