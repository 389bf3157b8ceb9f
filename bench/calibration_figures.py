#!/usr/bin/env python3
"""Calibration figures (issue 21, part 7): campaigns on synthetic experiments, through the service.

    bench/calibration_figures.py [--build DIR] [--out DIR] [--cases 2r,3r-table2] [--elements 2000]
        [--replicates 2] [--budget 40] [--workers 2] [--threads 1] [--final-strain 20]
        [--growth-rate G] [--candidates 2]

For each case, a synthetic "experiment" is our own model's drained triaxial test at known micro
parameters (the truth), on a sample seed no candidate uses (seed 1000; the candidates' replicates
use the campaign's seeds 1, 2, ...), so that the experiment differs from every candidate's sample as
a laboratory test would. Its q and eps_v against eps1 are imported with `demctl experiment import`,
and `demctl calibrate` starts from parameters 20-40 % away from the truth. The script then follows
the campaign to its end (polling `demctl campaign show --format json`) and prints, per parameter,
the truth, the calibrated value, its interval and whether the truth lies in it, and whether the
interval is within the issue's widths (0.1 in ang, 0.05 in alpha, 10 % in E_c, 1.5 deg in phi_mu);
and the runs used (jobs, replicates counted), early stops and failures.

Cases:
  2r         truth 2R ang 1.0, alpha 0.2, E_c 600 MPa, phi_mu 25 deg; start ang 0.7, alpha 0.26,
             E_c 420 MPa, phi_mu 32 deg (-30, +30, -30, +28 %)
  3r-switch  truth 3R ang 1.0, alpha 0.1, E_c 800 MPa, phi_mu 19 deg (Table 2's material at ang 1.0);
             the campaign starts on 2R (ang 0.7, alpha 0.13, E_c 560 MPa, phi_mu 25 deg); at 2,000
             elements 2R fits it (README, "Calibration figures"), so it does not switch
  3r-table2  truth Table 2's 3R itself (ang 1.30, alpha 0.1, E_c 800 MPa, phi_mu 19 deg: at 3R's
             crossing limit, 1.3012 at R_max/R_min 2), whose phi_c lies above 2R's reach; the campaign
             starts on 2R (ang 0.9, alpha 0.13, E_c 560 MPa, phi_mu 25 deg: -31, +30, -30, +32 %) and
             must switch to 3R at step (a)
Every test: RD 50 %, sigma3 110 kPa, R_max/R_min 2.

A server (its database and logs in OUT/service/) and --workers workers on loopback run every job;
rerunning with the same OUT reuses the finished experiments and campaigns (their ids are kept in
OUT/<case>/). Writes OUT/<case>/campaign.json and OUT/calibration_figures.csv. Not a test: at 2,000
elements a case takes hours on 2 cores. Python 3 standard library only.
"""
import argparse
import csv
import json
import os
import re
import subprocess
import sys
import time

CASES = {
    "2r": {"model": "2R", "truth": {"ang": 1.0, "alpha": 0.2, "ec": 600.0, "phi": 25.0},
           "start_model": "2R", "start": {"ang": 0.7, "alpha": 0.26, "ec": 420.0, "phi": 32.0}},
    "3r-switch": {"model": "3R", "truth": {"ang": 1.0, "alpha": 0.1, "ec": 800.0, "phi": 19.0},
                  "start_model": "2R", "start": {"ang": 0.7, "alpha": 0.13, "ec": 560.0, "phi": 25.0}},
    "3r-table2": {"model": "3R", "truth": {"ang": 1.3, "alpha": 0.1, "ec": 800.0, "phi": 19.0},
                  "start_model": "2R", "start": {"ang": 0.9, "alpha": 0.13, "ec": 560.0, "phi": 25.0}},
}
RD, SIGMA3, EXPERIMENT_SEED = 50, 110, 1000
# The widest acceptable interval per parameter: half-widths in the parameter's unit (E_c relative).
MAX_HALF_WIDTH = {"ang": 0.1, "alpha": 0.05, "ec": 0.10, "phi": 1.5}
# campaign show's step names and parameters -> this script's keys
STEP_PARAMETER = {"ang": "ang", "alpha": "alpha", "E_c": "ec", "phi_mu": "phi"}
BEST_KEY = {"ang": "ang", "alpha": "alpha", "ec": "E_c_MPa", "phi": "phi_mu_deg"}


def run(cmd, **kw):
    r = subprocess.run(cmd, text=True, capture_output=True, **kw)
    if r.returncode != 0:
        sys.exit(f"calibration_figures.py: {' '.join(cmd)} exited {r.returncode}: {r.stderr.strip()}")
    return r.stdout


class Service:
    """A dem-server on ephemeral loopback ports and its workers, stopped on exit (each worker once,
    so that it checkpoints and hands its job back)."""

    def __init__(self, build, out, workers, threads):
        self.dir = os.path.join(out, "service")
        os.makedirs(self.dir, exist_ok=True)
        self.procs = []
        server_out = os.path.join(self.dir, "server.out")
        self.server = subprocess.Popen(
            [os.path.join(build, "server", "dem-server"), "--listen", "127.0.0.1:0", "--http", "127.0.0.1:0",
             "--db", os.path.join(self.dir, "demservice.db")],
            stdout=open(server_out, "w"), stderr=open(os.path.join(self.dir, "server.log"), "a"))
        self.address = None
        for _ in range(100):
            with open(server_out) as f:
                m = re.search(r"^dem-server listening on (\S+)", f.read(), re.M)
            if m:
                self.address = m.group(1)
                break
            time.sleep(0.1)
        if not self.address:
            self.stop()
            sys.exit(f"calibration_figures.py: the server did not start; see {self.dir}/server.log")
        for w in range(workers):
            self.procs.append(subprocess.Popen(
                [os.path.join(build, "worker", "dem-worker"), "--server", self.address, "--threads", str(threads),
                 "--name", f"calibration-{w + 1}"],
                stderr=open(os.path.join(self.dir, f"worker-{w + 1}.log"), "a")))
        print(f"service: dem-server at {self.address}, {workers} workers", file=sys.stderr)

    def stop(self):
        for p in self.procs + [self.server]:
            if p.poll() is None:
                p.terminate()
        for p in self.procs + [self.server]:
            try:
                p.wait(timeout=120)
            except subprocess.TimeoutExpired:
                p.kill()


def flags(model, p):
    return ["--model", model, "--ang", str(p["ang"]), "--alpha", str(p["alpha"]), "--ec", str(p["ec"]),
            "--phi", str(p["phi"])]


def experiment(demctl, env, args, name, case, dirpath):
    """Runs (or reuses) the synthetic experiment of a case and imports it as experiment NAME."""
    done = os.path.join(dirpath, "experiment.csv")
    if not os.path.exists(done):
        id_file = os.path.join(dirpath, "experiment_job")
        if not os.path.exists(id_file):
            out = run([demctl, "submit", "triaxial", *flags(case["model"], case["truth"]), *common(args),
                       "--seed", str(EXPERIMENT_SEED)], env=env)
            with open(id_file, "w") as f:
                f.write(out.strip().splitlines()[-1].strip() + "\n")
        job = open(id_file).read().strip()
        print(f"{name}: experiment job {job} (truth {case['model']} {case['truth']})", file=sys.stderr)
        if subprocess.run([demctl, "watch", job], env=env, stdout=subprocess.DEVNULL,
                          stderr=subprocess.DEVNULL).returncode != 0:
            sys.exit(f"calibration_figures.py: the experiment job {job} did not succeed (demctl show {job})")
        samples = os.path.join(dirpath, "experiment-samples.csv")
        if os.path.exists(samples):
            os.remove(samples)
        run([demctl, "results", job, "--format", "csv", "--out", samples], env=env)
        with open(samples) as f, open(done + ".part", "w", newline="") as g:
            w = csv.writer(g)
            w.writerow(["eps1 [-]", "q [Pa]", "epsv [-]"])
            for r in csv.DictReader(f):
                w.writerow([r["eps1"], r["q"], r["epsv"]])
        os.replace(done + ".part", done)
    listed = run([demctl, "experiment", "list"], env=env)
    if not re.search(rf"^{re.escape(name)}\b", listed, re.M):
        run([demctl, "experiment", "import", done, "--sigma3", str(SIGMA3), "--rd", str(RD), "--name", name,
             "--epsv-positive", "dilation"], env=env)


def common(args):
    return ["--elements", str(args.elements), "--rd", str(RD), "--sigma3", str(SIGMA3),
            "--final-strain", str(args.final_strain), "--growth-rate", str(args.growth_rate)]


def campaign(demctl, env, args, name, case, dirpath):
    id_file = os.path.join(dirpath, "campaign_id")
    if not os.path.exists(id_file):
        out = run([demctl, "calibrate", "--experiment", name, *flags(case["start_model"], case["start"]),
                   "--elements", str(args.elements), "--growth-rate", str(args.growth_rate),
                   "--budget", str(args.budget), "--replicates", str(args.replicates),
                   "--candidates", str(args.candidates), "--seed", "1"], env=env)
        m = re.search(r"campaign (\d+)", out) or re.search(r"(\d+)\s*$", out.strip())
        if not m:
            sys.exit(f"calibration_figures.py: no campaign id in demctl calibrate's output: {out!r}")
        with open(id_file, "w") as f:
            f.write(m.group(1) + "\n")
    cid = open(id_file).read().strip()
    last = None
    while True:
        c = json.loads(run([demctl, "campaign", "show", cid, "--format", "json"], env=env))
        line = f"{name}: campaign {cid} {c['state']}, step {c.get('step')}, {c.get('jobs')} jobs: {c.get('message')}"
        if line != last:
            print(line, file=sys.stderr)
            last = line
        if c["state"] not in ("running", "queued"):
            break
        time.sleep(15)
    with open(os.path.join(dirpath, "campaign.json"), "w") as f:
        json.dump(c, f, indent=1)
    return c


def runs_of(c):
    """(runs, early stops, failures): runs are the replicate jobs of every candidate (an early-stopped
    candidate's count: they were started); early stops and failures are candidates, as campaign show
    counts them."""
    runs = sum(len(k.get("replicates") or [k]) for k in c["candidates"])
    early = c.get("early_stops", sum(1 for k in c["candidates"] if k.get("early_stop")))
    failed = c.get("failed_candidates", 0)
    return runs, early, failed


def report(name, case, c):
    rows = []
    best = c.get("best") or {}
    last_interval = {}
    for s in c["steps"]:  # the last step of each parameter (a later model's pass replaces the earlier)
        iv = s.get("interval") or {}
        key = STEP_PARAMETER.get(iv.get("parameter", ""))
        if key:
            last_interval[key] = iv
    runs, early, failed = runs_of(c)
    model = best.get("model", "?")
    print(f"\n{name}: {c['state']}: {c.get('message')}", file=sys.stderr)
    print(f"  model: truth {case['model']}, calibrated {model}; runs {runs}, early stops {early}, failures {failed}",
          file=sys.stderr)
    for key in ("ang", "alpha", "ec", "phi"):
        truth = case["truth"][key]
        got = best.get(BEST_KEY[key])
        iv = last_interval.get(key, {})
        inside = wide = None
        if iv.get("available"):
            inside = iv["low"] <= truth <= iv["high"]
            half = iv["relative_half_width"] if key == "ec" else iv["half_width"]
            wide = half <= MAX_HALF_WIDTH[key]
        print(f"  {key:5} truth {truth:<7g} calibrated {got if got is not None else '-':<10} "
              f"{iv.get('text', 'no interval')}  truth inside: {inside}  width ok: {wide}", file=sys.stderr)
        rows.append([name, case["model"], model, key, truth, got, iv.get("low"), iv.get("high"), inside, wide,
                     runs, early, failed, c["state"]])
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    ap.add_argument("--build", default=os.path.join(root, "build"))
    ap.add_argument("--out", default=os.path.join(root, "build", "calibration-figures"))
    ap.add_argument("--cases", default="2r,3r-table2")
    ap.add_argument("--elements", type=int, default=2000)
    ap.add_argument("--replicates", type=int, default=2)
    ap.add_argument("--budget", type=int, default=40)
    ap.add_argument("--candidates", type=int, default=2)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--final-strain", type=float, default=20.0, help="[%%]")
    ap.add_argument("--growth-rate", type=float, default=5e-5)
    args = ap.parse_args()
    cases = args.cases.split(",")
    for k in cases:
        if k not in CASES:
            sys.exit(f"--cases {k}: allowed {', '.join(CASES)}")
    demctl = os.path.join(args.build, "client", "demctl")
    if not os.access(demctl, os.X_OK):
        sys.exit(f"no {demctl}: build first (deploy/test.sh or cmake --build build)")
    os.makedirs(args.out, exist_ok=True)
    service = Service(args.build, args.out, args.workers, args.threads)
    env = dict(os.environ, DEMCTL_SERVER=service.address)
    rows = []
    try:
        for k in cases:
            name = f"synthetic-{k}-{args.elements}"
            dirpath = os.path.join(args.out, k)
            os.makedirs(dirpath, exist_ok=True)
            experiment(demctl, env, args, name, CASES[k], dirpath)
            rows += report(name, CASES[k], campaign(demctl, env, args, name, CASES[k], dirpath))
    finally:
        service.stop()
    table = os.path.join(args.out, "calibration_figures.csv")
    with open(table, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["case", "truth_model", "calibrated_model", "parameter", "truth", "calibrated", "low", "high",
                    "truth_inside", "width_ok", "runs", "early_stops", "failures", "state"])
        w.writerows(rows)
    print(f"wrote {table}", file=sys.stderr)


if __name__ == "__main__":
    main()
