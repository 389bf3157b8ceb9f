#!/usr/bin/python3
"""Issue 22: dem-workers as a Slurm job array, on a real one-node Slurm cluster on this machine.

Starts munged (a private key and socket), slurmctld and slurmd (a slurm.conf written here: this
host as the one node, 2 CPUs, cons_tres with CR_CPU so that two 1-CPU tasks run at once, free
ports, every state, spool, log and pid file in a temporary folder), and a dem-server with a token
file on 127.0.0.1. Then `sbatch deploy/slurm/dem-workers.sbatch` as an array of two workers (one
CPU each, the worker token in DEM_WORKER_TOKEN_FILE) against it, and:
  - a long triaxial job and a sweep of small ones submitted with demctl all succeed on those two
    workers (each job's worker is one of the array's tasks: slurm-<array job>-<task>-<host>);
  - `scancel <array job>_<task>` of the task whose worker runs the long job, once it has samples:
    Slurm's SIGTERM reaches the worker once, which checkpoints and hands the job back (the server's
    lease timeout is 600 s: nothing else could queue it again in time); the other task's worker
    resumes it from the checkpoint (attempt 2) and its samples equal those of `demctl run` of the
    same spec, byte for byte (`demctl results --format csv` against run's samples.csv, as test_faults);
  - `scancel --batch --signal=USR1` of the other task, what `--signal=B:USR1@120` does at the time
    limit: the batch shell passes one SIGTERM on to its worker, which stops; the task COMPLETED.
Every wait is a poll with a deadline, the whole test is bounded (TEST_SECONDS), and every daemon and
job it started is stopped and its temporary folder removed, whatever happens. A missing package is a
failure, never a skip: deploy/bootstrap.sh installs slurm-wlm and munge. Needs root (slurmd).
On failure (or with DEM_TEST_LOGS=1) it prints the logs of every daemon and worker.

Usage: slurm_cluster_test.py DEM_SERVER DEM_WORKER DEMCTL
"""
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

TEST_SECONDS = 600
SOURCE_DIR = Path(__file__).resolve().parent.parent
SBATCH_SCRIPT = SOURCE_DIR / "deploy" / "slurm" / "dem-workers.sbatch"
# tests/service_fixture.hpp's kLong and kSmall: ~15 s of shear with ~140 samples; ~1 s a job.
LONG = ["--model", "1R", "--ang", "0", "--elements", "1000", "--ec", "10", "--phi", "30", "--growth-rate", "1e-3",
        "--rd", "50", "--sigma3", "20", "--n-min", "0.42", "--n-max", "0.47", "--final-strain", "5",
        "--inertial-number", "6.7e-5"]
SMALL = ["--model", "1R", "--ang", "0", "--elements", "100", "--ec", "10", "--phi", "30", "--growth-rate", "1e-3",
         "--final-strain", "0.5", "--inertial-number", "5e-3"]
COMMANDS = ["munged", "mungekey", "munge", "unmunge", "slurmctld", "slurmd", "sbatch", "squeue", "scancel",
            "scontrol", "sinfo"]

start = time.monotonic()
deadline = start + TEST_SECONDS


class Failure(Exception):
    pass


def log(msg):
    print(f"[{time.monotonic() - start:6.1f} s] {msg}", flush=True)


def remaining():
    return deadline - time.monotonic()


def poll(what, check, seconds, interval=0.5):
    """check() until it returns something truthy (returned), at most `seconds` (and the test's bound)."""
    end = min(time.monotonic() + seconds, deadline)
    while True:
        value = check()
        if value:
            return value
        if time.monotonic() > end:
            raise Failure(f"timed out waiting for {what}")
        time.sleep(interval)


def free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("", 0))
        return s.getsockname()[1]


class Cluster:
    def __init__(self, server_bin, worker_bin, demctl_bin):
        self.server_bin, self.worker_bin, self.demctl_bin = server_bin, worker_bin, demctl_bin
        self.root = Path(tempfile.mkdtemp(prefix="dem-slurm-test."))
        # munged wants every folder on its socket's path searchable by all.
        self.root.chmod(0o755)
        self.conf = self.root / "slurm.conf"
        self.host = socket.gethostname().split(".")[0]
        self.daemons = []  # (name, Popen), in start order
        self.array_job = None
        self.address = None
        # The Slurm commands read this cluster's configuration; nothing of a Slurm job this test may
        # itself run in leaks into them.
        self.env = {k: v for k, v in os.environ.items() if not k.startswith("SLURM_")}
        self.env["SLURM_CONF"] = str(self.conf)
        self.env["PATH"] = self.env.get("PATH", "/usr/bin:/bin") + ":/usr/sbin:/sbin"

    # -- processes -----------------------------------------------------------------------------
    def run(self, args, timeout=60, check=True, cwd=None, bounded=True):
        if bounded:  # by the test's own bound too (not in the cleanup, which runs after it)
            timeout = max(1.0, min(timeout, remaining()))
        try:
            p = subprocess.run(args, env=self.env, cwd=cwd or self.root, capture_output=True, text=True,
                               timeout=timeout)
        except subprocess.TimeoutExpired:
            raise Failure(f"{' '.join(map(str, args))}: no answer within {timeout:.0f} s")
        if check and p.returncode != 0:
            raise Failure(f"{' '.join(map(str, args))} exited {p.returncode}:\n{p.stdout}{p.stderr}")
        return p

    def start_daemon(self, name, args):
        out = open(self.root / f"{name}.log", "w")
        # Its own session: a signal to the test's process group does not reach it; the test stops
        # it itself, in order (jobs first, then slurmd, slurmctld, munged).
        p = subprocess.Popen(args, env=self.env, cwd=self.root, stdout=out, stderr=subprocess.STDOUT,
                             stdin=subprocess.DEVNULL, start_new_session=True)
        out.close()
        self.daemons.append((name, p))
        return p

    def alive(self, name):
        p = dict(self.daemons)[name]
        if p.poll() is not None:
            raise Failure(f"{name} exited {p.returncode}:\n{self.text(name + '.log')}")
        return True

    def text(self, name):
        try:
            return (self.root / name).read_text(errors="replace")
        except OSError:
            return ""

    # -- munge and Slurm -----------------------------------------------------------------------
    def start_munge(self):
        d = self.root / "munge"
        d.mkdir(mode=0o755)
        self.socket = d / "munge.socket"
        self.run(["mungekey", "--create", f"--keyfile={d / 'munge.key'}"])
        self.start_daemon("munged", ["munged", "--foreground", f"--key-file={d / 'munge.key'}",
                                     f"--socket={self.socket}", f"--pid-file={d / 'munged.pid'}",
                                     f"--seed-file={d / 'munged.seed'}", f"--log-file={d / 'munged.log'}"])

        def works():
            self.alive("munged")
            if not self.socket.exists():
                return False
            cred = self.run(["munge", "-n", "-S", str(self.socket)], check=False)
            if cred.returncode != 0:
                return False
            p = subprocess.run(["unmunge", "-S", str(self.socket)], input=cred.stdout, env=self.env,
                               capture_output=True, text=True, timeout=30)
            return p.returncode == 0
        poll("munged to encode and decode a credential", works, 30)
        log(f"munged up ({self.socket})")

    def write_slurm_conf(self):
        # This host by name (slurmctld and slurmd check it is theirs), reached on 127.0.0.1: no name
        # lookup, nothing beyond loopback.
        for d in ("state", "spool"):
            (self.root / d).mkdir()
        r = self.root
        self.conf.write_text(f"""# A one-node cluster for tests/slurm_cluster_test.py (removed with its folder).
ClusterName=demtest
SlurmctldHost={self.host}(127.0.0.1)
SlurmctldPort={free_port()}
SlurmdPort={free_port()}
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket={self.socket}
StateSaveLocation={r}/state
SlurmdSpoolDir={r}/spool
SlurmctldPidFile={r}/slurmctld.pid
SlurmdPidFile={r}/slurmd.pid
SlurmctldLogFile={r}/slurmctld-file.log
SlurmdLogFile={r}/slurmd-file.log
MailProg=/bin/true
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
SchedulerType=sched/builtin
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
# Seconds between the SIGTERM of scancel and the SIGKILL: the hand-back takes well under one.
KillWait=120
NodeName={self.host} NodeAddr=127.0.0.1 CPUs=2 State=UNKNOWN
PartitionName=test Nodes={self.host} Default=YES MaxTime=INFINITE State=UP
""")

    def start_slurm(self):
        self.write_slurm_conf()
        # -i: ignore any state (there is none: a fresh StateSaveLocation).
        self.start_daemon("slurmctld", ["slurmctld", "-D", "-i", "-f", str(self.conf)])

        def controller_up():
            self.alive("slurmctld")
            p = self.run(["scontrol", "ping"], check=False)
            return p.returncode == 0 and "UP" in p.stdout
        poll("slurmctld to answer scontrol ping", controller_up, 60)
        self.start_daemon("slurmd", ["slurmd", "-D", "-f", str(self.conf), "-N", self.host])

        def node_idle():
            self.alive("slurmd")
            p = self.run(["sinfo", "-h", "-N", "-n", self.host, "-o", "%T %c"], check=False)
            return p.returncode == 0 and p.stdout.split() == ["idle", "2"]
        poll(f"node {self.host} idle with 2 CPUs in sinfo", node_idle, 60)
        log(f"slurmctld and slurmd up, node {self.host} idle with 2 CPUs")

    def array_tasks(self, bounded=True):
        """{task: state} of the array job's tasks (ended ones too, while slurmctld keeps them)."""
        p = self.run(["squeue", "-h", "-t", "all", "-j", self.array_job, "-o", "%i %T"], check=False,
                     bounded=bounded)
        tasks = {}
        for line in p.stdout.splitlines():
            job, _, state = line.strip().partition(" ")
            if job.startswith(self.array_job + "_") and job[len(self.array_job) + 1:].isdigit():
                tasks[int(job[len(self.array_job) + 1:])] = state
        return tasks

    # -- dem-server and demctl -----------------------------------------------------------------
    def start_server(self):
        tokens = self.root / "tokens"
        self.user_token, self.worker_token = self.root / "user.token", self.root / "worker.token"
        user, worker = secrets.token_hex(32), secrets.token_hex(32)
        for f, text in ((tokens, f"tester submit {user}\nslurm-workers worker {worker}\n"),
                        (self.user_token, user + "\n"), (self.worker_token, worker + "\n")):
            f.write_text(text)
            f.chmod(0o600)
        # A lease outlives the test: only the hand-back can queue the job again in time.
        self.start_daemon("dem-server", [self.server_bin, "--listen", "127.0.0.1:0", "--db", str(self.root / "dem.db"),
                                         "--tokens", str(tokens), "--lease-timeout-ms", "600000"])
        prefix = "dem-server listening on "

        def listening():
            self.alive("dem-server")
            for line in self.text("dem-server.log").splitlines():
                if line.startswith(prefix):
                    return line[len(prefix):].strip()
            return None
        self.address = poll("dem-server's listening line", listening, 30)
        log(f"dem-server listening on {self.address}")

    def demctl(self, args, timeout=60):
        return self.run([self.demctl_bin] + args[:1] + ["--server", self.address, "--token-file", str(self.user_token)]
                        + args[1:], timeout=timeout)

    def demctl_sub(self, sub, args, timeout=60):
        """A two-word command (sweep triaxial, submit triaxial): the connection flags after both."""
        return self.run([self.demctl_bin] + sub + ["--server", self.address, "--token-file", str(self.user_token)]
                        + args, timeout=timeout)

    def show(self, job_id):
        return json.loads(self.demctl(["show", str(job_id), "--format", "json"]).stdout)

    # -- cleanup -------------------------------------------------------------------------------
    def cleanup(self):
        if self.array_job:
            self.run(["scancel", self.array_job], check=False, timeout=30, bounded=False)
            try:
                # Until slurmd has ended every task (its workers exited or were SIGKILLed).
                poll_end = time.monotonic() + 60
                while time.monotonic() < poll_end:
                    tasks = self.array_tasks(bounded=False).values()
                    if all(s not in ("RUNNING", "COMPLETING", "PENDING") for s in tasks):
                        break
                    time.sleep(0.5)
                else:
                    self.run(["scancel", "--signal=KILL", "--full", self.array_job], check=False, timeout=30,
                             bounded=False)
                    time.sleep(2)
            except Exception as e:  # slurmctld gone: the last resort below still applies
                log(f"cleanup: {e}")
        for name, p in reversed(self.daemons):
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait(timeout=20)
        # Last resort: a process still carrying this cluster's SLURM_CONF (a slurmstepd, a worker)
        # is one this test made, whoever its parent now is.
        marker = f"SLURM_CONF={self.conf}".encode()
        for d in Path("/proc").iterdir():
            if not d.name.isdigit() or int(d.name) == os.getpid():
                continue
            try:
                if marker in (d / "environ").read_bytes().split(b"\0"):
                    log(f"cleanup: killing left-over process {d.name} ({(d / 'comm').read_text().strip()})")
                    os.kill(int(d.name), signal.SIGKILL)
            except (OSError, ProcessLookupError):
                pass
        shutil.rmtree(self.root, ignore_errors=True)

    def dump_logs(self):
        for f in sorted(self.root.glob("*.log")):
            print(f"----- {f.name} -----\n{f.read_text(errors='replace')[-6000:]}", flush=True)


def test(c):
    c.start_munge()
    c.start_slurm()
    c.start_server()

    # The array: two workers, one CPU each, running at once on the 2-CPU node.
    c.env.update({"DEM_SERVER": c.address, "DEM_WORKER": c.worker_bin, "DEM_WORKER_TOKEN_FILE": str(c.worker_token)})
    p = c.run(["sbatch", "--parsable", "--array=1-2", "--cpus-per-task=1", "--time=20",
               f"--output={c.root}/dem-worker-%A_%a.log", f"--chdir={c.root}", str(SBATCH_SCRIPT)])
    c.array_job = p.stdout.strip().split(";")[0]
    log(f"sbatch: array job {c.array_job}")

    def both_running():
        tasks = c.array_tasks()
        if any(s not in ("PENDING", "RUNNING") for s in tasks.values()):
            raise Failure(f"an array task ended early: {tasks}")
        return tasks == {1: "RUNNING", 2: "RUNNING"}
    poll("both array tasks RUNNING at once", both_running, 60)
    names = {t: f"slurm-{c.array_job}-{t}-{c.host}" for t in (1, 2)}
    log(f"both tasks running: workers {names[1]} and {names[2]}")

    # The long job first (leased at once), then a sweep of small ones (with their porosity-bounds job
    # and a preparation job per sigma3).
    long_id = int(c.demctl_sub(["submit", "triaxial"], LONG).stdout.split()[-1])
    c.demctl_sub(["sweep", "triaxial"], SMALL + ["--rd", "40,60", "--sigma3", "20,40", "--name", "slurm-sweep"])
    log(f"submitted job {long_id} (long) and sweep slurm-sweep (4 small jobs)")

    def running_with_samples():
        j = c.show(long_id)
        if j["state"] in ("succeeded", "failed", "cancelled"):
            raise Failure(f"job {long_id} ended before the scancel: {json.dumps(j)}")
        return j if j["state"] == "running" and j.get("sample_count", 0) >= 5 else None
    running = poll(f"job {long_id} running with 5 samples", running_with_samples, 300)
    holder = running["worker"]
    task = next((t for t, n in names.items() if n == holder), None)
    if task is None:
        raise Failure(f"job {long_id} runs on {holder!r}, none of the array's workers {names}")
    other = 3 - task
    log(f"job {long_id} running on {holder} ({running['sample_count']} samples): scancel {c.array_job}_{task}")
    c.run(["scancel", f"{c.array_job}_{task}"])

    # The task ends once its worker has handed the job back and exited; the other one keeps running.
    def task_ended():
        tasks = c.array_tasks()
        if tasks.get(other) != "RUNNING":
            raise Failure(f"task {other} is not running: {tasks}")
        return tasks.get(task) not in ("RUNNING", "COMPLETING", None) and tasks
    tasks = poll(f"array task {task} to end", task_ended, 120)
    log(f"array tasks after the scancel: {tasks}")
    stopped = c.text(f"dem-worker-{c.array_job}_{task}.log")
    for expected in ("received SIGTERM", "final checkpoint stored; handed back to the server"):
        if expected not in stopped:
            raise Failure(f"the cancelled task's worker log has no {expected!r}:\n{stopped}")
    if "second signal: exiting now" in stopped:
        raise Failure(f"the cancelled task's worker got a second signal (exited without handing back):\n{stopped}")
    if stopped.count("received SIGTERM") != 1:
        raise Failure(f"the cancelled task's worker got SIGTERM more than once:\n{stopped}")

    def ended():
        j = c.show(long_id)
        return j if j["state"] in ("succeeded", "failed", "cancelled") else None
    done = poll(f"job {long_id} to end on the other worker", ended, 400)
    if done["state"] != "succeeded" or done.get("attempt") != 2 or done.get("worker") != names[other]:
        raise Failure(f"job {long_id} should have succeeded on {names[other]} at attempt 2: {json.dumps(done)}")
    resumed = c.text(f"dem-worker-{c.array_job}_{other}.log")
    if "resumes from its checkpoint" not in resumed:
        raise Failure(f"task {other}'s worker did not resume job {long_id} from its checkpoint:\n{resumed}")
    log(f"job {long_id} succeeded on {names[other]} (attempt 2, resumed from the checkpoint)")

    # Every job of the server (the sweep, its bounds job, the long one) succeeded on the array's workers.
    def all_ended():
        jobs = json.loads(c.demctl(["jobs", "--format", "json"]).stdout)
        return jobs if jobs and all(j["state"] in ("succeeded", "failed", "cancelled") for j in jobs) else None
    jobs = poll("every job to end", all_ended, 300)
    if len(jobs) < 6:
        raise Failure(f"expected the long job, 4 sweep jobs and their bounds job at least, got {len(jobs)}: "
                      f"{json.dumps(jobs)}")
    for j in jobs:
        shown = c.show(j["id"])
        if shown["state"] != "succeeded" or shown.get("worker") not in names.values():
            raise Failure(f"job {j['id']} did not succeed on an array worker: {json.dumps(shown)}")
    log(f"all {len(jobs)} jobs succeeded on the array's workers")

    # The other task as at its time limit (--signal=B:USR1@120): USR1 to the batch shell alone, which
    # passes SIGTERM on to its (now idle) worker; the worker exits 0 and so does the task.
    c.run(["scancel", "--batch", "--signal=USR1", f"{c.array_job}_{other}"])

    def other_ended():
        state = c.array_tasks().get(other)
        return state not in ("RUNNING", "COMPLETING", None) and state
    state = poll(f"array task {other} to end after USR1", other_ended, 120)
    last = c.text(f"dem-worker-{c.array_job}_{other}.log")
    if state != "COMPLETED" or last.count("received SIGTERM") != 1 or "second signal: exiting now" in last \
            or "stopped after" not in last:
        raise Failure(f"task {other} ended {state} after USR1 to its shell (expected COMPLETED, one SIGTERM, "
                      f"a clean stop):\n{last}")
    log(f"USR1 to task {other}'s batch shell: its worker got one SIGTERM and stopped, task {state}")

    # The same spec run in one process, uninterrupted: the same samples, byte for byte.
    ref = c.root / "reference"
    c.run([c.demctl_bin, "run", "triaxial"] + LONG + ["--threads", "1", "--out", str(ref)], timeout=400)
    expected = (ref / "samples.csv").read_text()
    got = c.demctl(["results", str(long_id), "--format", "csv"]).stdout
    if expected.count("\n") <= 30:
        raise Failure(f"the reference run has only {expected.count(chr(10))} lines")
    if got != expected:
        raise Failure(f"job {long_id}'s samples differ from demctl run's ({len(got)} vs {len(expected)} bytes)")
    log(f"job {long_id}'s samples equal demctl run's ({expected.count(chr(10)) - 1} samples)")


def main():
    if len(sys.argv) != 4:
        print(__doc__, file=sys.stderr)
        return 2
    bins = [str(Path(a).resolve()) for a in sys.argv[1:]]
    path = os.environ.get("PATH", "/usr/bin:/bin") + ":/usr/sbin:/sbin"
    missing = [c for c in COMMANDS if shutil.which(c, path=path) is None]
    if missing:
        print(f"FAIL: missing {', '.join(missing)}: deploy/bootstrap.sh installs them (slurm-wlm, munge)", flush=True)
        return 1
    if os.geteuid() != 0:
        print("FAIL: the one-node Slurm cluster needs root (slurmd launches the jobs)", flush=True)
        return 1
    for b in bins:
        if not os.access(b, os.X_OK):
            print(f"FAIL: {b} is not an executable", flush=True)
            return 1

    # SIGTERM/SIGINT/SIGHUP (ctest, a terminal): clean up like any other failure.
    def stop(sig, _frame):
        raise Failure(f"stopped by signal {sig}")
    for s in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
        signal.signal(s, stop)

    c = Cluster(*bins)
    log(f"test folder {c.root}")
    ok = False
    try:
        test(c)
        ok = True
        if os.environ.get("DEM_TEST_LOGS"):
            c.dump_logs()
    except Failure as e:
        print(f"FAIL: {e}", flush=True)
        c.dump_logs()
    except Exception:  # a bug of the test, or an answer it did not expect: a failure all the same
        print(f"FAIL: {traceback.format_exc()}", flush=True)
        c.dump_logs()
    finally:
        for s in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
            signal.signal(s, signal.SIG_IGN)  # nothing cuts the cleanup short
        c.cleanup()
    leftover = c.root.exists()
    log(("PASS" if ok else "FAIL") + (f" (could not remove {c.root})" if leftover else ""))
    return 0 if ok and not leftover else 1


if __name__ == "__main__":
    sys.exit(main())
