#!/usr/bin/python3
"""Drives dem-server's dashboard in headless Chromium over the DevTools protocol (python3-websocket).

  dashboard_browser.py --url http://127.0.0.1:PORT/ --token T --job ID --screenshot job.png
                       [--sweep NAME --sweep-screenshot sweep.png --sweep-curves N] [--timeout S]

Opens URL#token=T, checks the job list shows job ID in the state the API reports, opens the job's
view, waits until its q-eps1 plot shows points and until their number grows (samples streaming in
through the long poll), takes a screenshot; then the sweep view when asked: its plots overlay at
least N curves, with a legend, and a screenshot. Exit 0 when
all held, 1 with a message on stderr otherwise. Chromium and all its children are killed on every
path (it runs in a process group of its own), and its profile folder is removed.
"""
import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import urllib.parse
import urllib.request

try:
    import websocket  # python3-websocket
except ImportError:
    sys.exit("dashboard_browser.py: python3-websocket is missing: run deploy/bootstrap.sh")


class Failure(Exception):
    pass


class DevTools:
    """One page target: send() a command and wait for its reply (events in between are dropped)."""

    def __init__(self, ws_url, timeout):
        self.ws = websocket.create_connection(ws_url, timeout=timeout, suppress_origin=True)
        self.next_id = 0

    def send(self, method, **params):
        self.next_id += 1
        self.ws.send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == self.next_id:
                if "error" in msg:
                    raise Failure(f"{method}: {msg['error']}")
                return msg.get("result", {})

    def eval(self, expression):
        r = self.send("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in r:
            raise Failure(f"page script {expression!r} threw: {r['exceptionDetails']}")
        return r.get("result", {}).get("value")

    def close(self):
        try:
            self.ws.close()
        except Exception:
            pass


def wait_for(what, check, deadline, period=0.25):
    """Polls check() until it returns a true value (returned) or the deadline passes (Failure)."""
    last = None
    while time.monotonic() < deadline:
        last = check()
        if last:
            return last
        time.sleep(period)
    raise Failure(f"timed out waiting for {what} (last: {last!r})")


def start_chromium(profile):
    args = ["chromium", "--headless=new", "--no-sandbox", "--disable-gpu", "--remote-debugging-port=0",
            f"--user-data-dir={profile}", "--no-first-run", "--no-default-browser-check", "--hide-scrollbars",
            "--window-size=1280,1500", "about:blank"]
    try:
        return subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    except FileNotFoundError:
        raise Failure("chromium is missing: run deploy/bootstrap.sh")


def devtools_port(proc, profile, deadline):
    """Chromium writes the port it chose to PROFILE/DevToolsActivePort (first line)."""
    path = os.path.join(profile, "DevToolsActivePort")

    def ready():
        if proc.poll() is not None:
            raise Failure(f"chromium exited with {proc.returncode}: {proc.stderr.read().decode(errors='replace')[-2000:]}")
        try:
            with open(path) as f:
                first = f.readline().strip()
            return int(first) if first else None
        except (OSError, ValueError):
            return None

    return wait_for("chromium's DevTools port", ready, deadline)


def page_target(port, deadline):
    def find():
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=5) as r:
                targets = json.load(r)
        except OSError:
            return None
        pages = [t for t in targets if t.get("type") == "page" and t.get("webSocketDebuggerUrl")]
        return pages[0]["webSocketDebuggerUrl"] if pages else None

    return wait_for("a page target", find, deadline)


def api_get(base, token, path):
    req = urllib.request.Request(f"{base}{path}", headers={"Authorization": f"Bearer {token}"})
    with urllib.request.urlopen(req, timeout=10) as r:
        return json.load(r)


def api_job(base, token, job):
    return api_get(base, token, f"api/jobs/{job}")


def sweep_complete(base, token, sweep, shown):
    """Every job of the sweep has ended and the plot shows exactly the samples they recorded."""
    jobs = api_get(base, token, f"api/sweeps/{urllib.parse.quote(sweep)}?page_size=1000").get("jobs", [])
    ended = all(state_name(j["state"]) in ("succeeded", "failed", "cancelled") for j in jobs)
    return bool(jobs) and ended and shown == sum(int(j.get("sampleCount", 0)) for j in jobs)


def state_name(s):
    return s.replace("JOB_STATE_", "").lower()


def screenshot(page, path):
    shot = page.send("Page.captureScreenshot", format="png")
    import base64
    data = base64.b64decode(shot["data"])
    with open(path, "wb") as f:
        f.write(data)
    return len(data)


def page_error(page):
    return page.eval("(() => { const e = document.getElementById('error'); return e && !e.hidden ? e.textContent : ''; })()")


def run(opts):
    base = opts.url if opts.url.endswith("/") else opts.url + "/"
    deadline = time.monotonic() + opts.timeout
    profile = tempfile.mkdtemp(prefix="dash-chromium.")
    proc = None
    page = None
    try:
        proc = start_chromium(profile)
        port = devtools_port(proc, profile, deadline)
        page = DevTools(page_target(port, deadline), timeout=30)
        page.send("Page.enable")
        page.send("Runtime.enable")
        page.send("Emulation.setDeviceMetricsOverride", width=1280, height=1500, deviceScaleFactor=1, mobile=False)

        # The job list, with the token from the fragment (the page moves it to sessionStorage).
        page.send("Page.navigate", url=f"{base}#token={opts.token}")
        row = f"document.querySelector('tr[data-job-id=\"{opts.job}\"]')"
        wait_for("the job list to show the job", lambda: page.eval(f"!!{row}"), deadline)
        if "token=" in page.eval("location.href"):
            raise Failure("the token stayed in the address bar")

        def list_matches_api():
            shown = page.eval(f"{row} && {row}.dataset.state")
            return shown if shown == state_name(api_job(base, opts.token, opts.job)["state"]) else None

        shown = wait_for("the job list's state to match the API's", list_matches_api, deadline, period=0.5)
        print(f"job list: job {opts.job} {shown}")

        # The job view: the q-eps1 plot gets points, then more.
        page.eval(f"location.hash = '#job/{opts.job}'")
        points = "Number((document.querySelector('[data-plot=\"q\"]') || {dataset: {}}).dataset.points || 0)"
        first = wait_for("the q-eps1 plot to show points", lambda: page.eval(points), deadline)
        print(f"q-eps1 plot: {first} points")
        grown = wait_for("the q-eps1 plot to grow", lambda: (lambda n: n if n > first else None)(page.eval(points)),
                         deadline)
        print(f"q-eps1 plot grew to {grown} points")
        # A few more, so the picture shows a curve (or the job's end).
        wait_for("more points or the job's end",
                 lambda: page.eval(points) >= grown + 40 or state_name(api_job(base, opts.token, opts.job)["state"])
                 in ("succeeded", "failed", "cancelled"), deadline)
        for name in ("epsv", "porosity", "z"):
            n = page.eval(f"Number(document.querySelector('[data-plot=\"{name}\"]').dataset.points)")
            if n < grown:
                raise Failure(f"the {name} plot has {n} points, the q plot {grown}")
        err = page_error(page)
        if err:
            raise Failure(f"the page shows an error: {err}")
        size = screenshot(page, opts.screenshot)
        print(f"screenshot of the job view: {opts.screenshot} ({size} bytes)")

        if opts.sweep:
            page.eval(f"location.hash = '#sweep/{opts.sweep}'")
            series = "Number((document.querySelector('[data-plot=\"q\"]') || {dataset: {}}).dataset.series || 0)"
            wait_for(f"the sweep's q-eps1 plot to overlay {opts.sweep_curves} curves",
                     lambda: page.eval(series) >= opts.sweep_curves, deadline)
            wait_for("the sweep legend",
                     lambda: page.eval("document.querySelectorAll('.legend span').length") >= opts.sweep_curves,
                     deadline)
            # Let the curves grow a little (the view refreshes every few seconds); jobs that have ended
            # cannot grow, and then the overlay must hold every sample they recorded.
            n = page.eval(points)
            wait_for("the sweep's curves to grow, or to hold every sample of its ended jobs",
                     lambda: page.eval(points) > n or sweep_complete(base, opts.token, opts.sweep, page.eval(points)),
                     deadline, period=0.5)
            print(f"sweep view: {page.eval(series)} curves, {page.eval(points)} points")
            err = page_error(page)
            if err:
                raise Failure(f"the sweep view shows an error: {err}")
            if opts.sweep_screenshot:
                size = screenshot(page, opts.sweep_screenshot)
                print(f"screenshot of the sweep view: {opts.sweep_screenshot} ({size} bytes)")
        return 0
    finally:
        if page:
            page.close()
        if proc and proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGKILL)  # chromium and every child it started
            except ProcessLookupError:
                pass
        if proc:
            proc.wait()
            try:
                os.killpg(proc.pid, signal.SIGKILL)  # children left after the parent exited
            except ProcessLookupError:
                pass
        shutil.rmtree(profile, ignore_errors=True)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--url", required=True)
    p.add_argument("--token", default="")
    p.add_argument("--job", required=True, type=int)
    p.add_argument("--screenshot", required=True)
    p.add_argument("--sweep", default="")
    p.add_argument("--sweep-screenshot", default="")
    p.add_argument("--sweep-curves", type=int, default=1, help="curves the sweep view must overlay")
    p.add_argument("--timeout", type=float, default=240, help="for everything, in seconds")
    opts = p.parse_args()
    try:
        return run(opts)
    except Failure as e:
        print(f"dashboard_browser.py: FAILED: {e}", file=sys.stderr)
        return 1
    except Exception as e:  # a broken connection, a crashed browser: a failure with its reason
        print(f"dashboard_browser.py: FAILED: {type(e).__name__}: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
