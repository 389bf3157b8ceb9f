"""Fixtures: a real dem-server (127.0.0.1, a temporary database) and a real dem-worker, each a
subprocess killed and reaped by its finalizer whatever happens; every wait is bounded.

The binaries come from $DEM_SERVER_PATH, $DEM_WORKER_PATH and $DEMCTL_PATH (set by CTest,
tests/CMakeLists.txt).
"""
import os
import signal
import socket
import subprocess
import time

import pytest

SERVER = os.environ.get("DEM_SERVER_PATH", "dem-server")
WORKER = os.environ.get("DEM_WORKER_PATH", "dem-worker")
DEMCTL = os.environ.get("DEMCTL_PATH", "demctl")

# About a second per job on one thread (tests/service_fixture.hpp's kSmall), in the client's keywords.
SMALL = dict(model="1R", ang=0, elements=100, ec=10, phi=30, growth_rate=1e-3, final_strain=0.5,
             inertial_number=5e-3)
SMALL_FLAGS = ["--model", "1R", "--ang", "0", "--elements", "100", "--ec", "10", "--phi", "30",
               "--growth-rate", "1e-3", "--final-strain", "0.5", "--inertial-number", "5e-3"]
# Some 15 s of shear with ~140 samples, bounds given (kLong): long enough to watch, break and cancel.
LONG = dict(model="1R", ang=0, elements=1000, ec=10, phi=30, growth_rate=1e-3, rd=50, sigma3=20, n_min=0.42,
            n_max=0.47, final_strain=5, inertial_number=6.7e-5)


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def poll_until(done, timeout, what):
    deadline = time.monotonic() + timeout
    while True:
        value = done()
        if value:
            return value
        if time.monotonic() > deadline:
            raise TimeoutError("not within %s s: %s" % (timeout, what))
        time.sleep(0.05)


class Service:
    """dem-server on a database in `folder`, and dem-workers; stop() ends them (by their PIDs)."""

    def __init__(self, folder):
        self.folder = folder
        self.db = os.path.join(folder, "dem.db")
        self.server = None
        self.workers = []
        self.address = None
        self._files = 0

    def _log(self, stem):
        self._files += 1
        return open(os.path.join(self.folder, "%s.%d" % (stem, self._files)), "w+b")

    def start_server(self, port=0):
        out, err = self._log("server.out"), self._log("server.err")
        self.server = subprocess.Popen([SERVER, "--listen", "127.0.0.1:%d" % port, "--db", self.db],
                                       stdout=out, stderr=err, stdin=subprocess.DEVNULL)
        prefix = b"dem-server listening on "

        def line():
            out.seek(0)
            text = out.read()
            if b"\n" in text or self.server.poll() is not None:
                return text or b"(exited)"
            return None

        text = poll_until(line, 30, "dem-server's 'listening' line")
        if not text.startswith(prefix):
            err.seek(0)
            raise RuntimeError("dem-server did not start: %r %r" % (text, err.read()))
        self.address = text[len(prefix):text.index(b"\n")].decode()
        return self.address

    def stop_server(self, sig=signal.SIGTERM, timeout=30):
        if self.server is None:
            return
        if self.server.poll() is None:
            self.server.send_signal(sig)
            try:
                self.server.wait(timeout)
            except subprocess.TimeoutExpired:
                self.server.kill()
                self.server.wait(10)
        self.server = None

    def start_worker(self, name="w1"):
        w = subprocess.Popen([WORKER, "--server", self.address, "--threads", "1", "--name", name],
                             stdout=self._log(name + ".out"), stderr=self._log(name + ".err"),
                             stdin=subprocess.DEVNULL)
        self.workers.append(w)
        return w

    def demctl(self, *args, timeout=60):
        r = subprocess.run([DEMCTL, *args], capture_output=True, timeout=timeout, text=True,
                           env=dict(os.environ, DEMCTL_SERVER=self.address))
        return r

    def logs(self):
        out = []
        for name in sorted(os.listdir(self.folder)):
            if ".err" in name:
                with open(os.path.join(self.folder, name), "rb") as f:
                    out.append("---- %s ----\n%s" % (name, f.read()[-4000:].decode(errors="replace")))
        return "\n".join(out)

    def stop(self):
        for w in self.workers:
            if w.poll() is None:
                w.kill()
            w.wait(10)
        self.workers = []
        if self.server is not None and self.server.poll() is None:
            self.server.kill()
            self.server.wait(10)
        self.server = None


@pytest.fixture(scope="module")
def service(tmp_path_factory):
    s = Service(str(tmp_path_factory.mktemp("dem-service")))
    try:
        s.start_server()
        s.start_worker()
        yield s
    finally:
        s.stop()


@pytest.fixture
def own_service(tmp_path):
    """A server and worker of the test's own (e.g. to restart the server)."""
    s = Service(str(tmp_path))
    try:
        yield s
    finally:
        s.stop()


@pytest.fixture
def client(service):
    from demservice import Client

    with Client(service.address) as c:
        yield c


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if report.failed:
        for name in ("service", "own_service"):
            s = item.funcargs.get(name) if hasattr(item, "funcargs") else None
            if s is not None:
                report.sections.append(("logs of the test's processes", s.logs()))
