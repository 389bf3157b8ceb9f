#!/usr/bin/python3
"""Drives dem-server's dashboard in headless Chromium over the DevTools protocol (python3-websocket).

  dashboard_browser.py --url http://127.0.0.1:PORT/ --token T --job ID --screenshot job.png
                       [--sweep NAME --sweep-screenshot sweep.png --sweep-curves N] [--timeout S]
  dashboard_browser.py --mode act --url URL --token SUBMIT --read-token READ --packing-file P
                       --too-big-packing-file Q [--screenshot S]
  dashboard_browser.py --mode campaign --url URL --token SUBMIT --read-token READ --experiment NAME [--several-campaign ID]

act: a read token sees no submit link, form or cancel button and the API refuses its POST (403); a
submit token fills the form (demctl's fields and units, the server's defaults), sees the server's
refusal of a bad --sigma3 next to that field, submits a small job (then first on the start page,
newest first); a job with --cycles 1:0.5 --snapshots 0,1 that the API shows with exactly those wire
values (atStrain 0.01, unloadToFraction 0.5; snapshotStrains [0, 0.01]), after the server's refusals
of cycles and snapshots that are not ascending and the form's of a cycle that is not a number, each
next to its input; a sweep over --sigma3 20,30 whose --cycles and --snapshots lists every job gets
whole (a ';' in them refused first, as demctl sweep does); a job from packing file P (set through
DOM.setFileInputFiles) that the API shows with P's name and no RD, after the form's refusal of --rd
with --packing; the server's refusal (413) of packing file Q, over its body limit, next to --packing;
and cancels the first job from its view. The test checks P's text in the job through GetJob (the API
leaves packings out).

campaign: a submit token starts a campaign on the experiment from the browser (a refusal of
--candidates -1 next to the field first), the campaign view shows it running with its candidates
and the experiment's curve, and cancels it; a read token sees it without actions. With
--several-campaign ID, that campaign's view (on several experiments) shows each experiment, the
steps' per-experiment column, each candidate's value at each, and every experiment's curve.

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


# ---------------------------------------------------------------------------------------------------
# The dashboard that acts (issue 22): the form, its refusals, a sweep, a cancel, roles; a campaign.

def js(value):
    return json.dumps(value)


def click(page, selector):
    if not page.eval(f"(() => {{ const e = document.querySelector({js(selector)}); if (!e) return false; e.click(); return true; }})()"):
        raise Failure(f"nothing to click at {selector}")


def visible(page, selector):
    return page.eval(f"(() => {{ const e = document.querySelector({js(selector)}); return !!e && !e.hidden && e.offsetParent !== null; }})()")


def fill(page, form, values):
    """Sets the inputs of the form by their demctl flag (name=FLAG)."""
    for flag, value in values.items():
        ok = page.eval(f"(() => {{ const i = document.querySelector('#{form} input[name=\"{flag}\"]'); if (!i) return false; "
                       f"i.value = {js(value)}; return true; }})()")
        if not ok:
            raise Failure(f"the form #{form} has no input {flag}")


def go(page, hash_, deadline):
    page.eval(f"location.hash = {js(hash_)}")
    wait_for(f"the view {hash_}", lambda: page.eval("location.hash") == hash_ or (hash_ == "#" and page.eval("location.hash") == ""),
             deadline)


def page_post_status(page, path, token):
    """What the API answers the page's own POST with this token (a read token's submit)."""
    return page.eval(f"fetch({js(path)}, {{method: 'POST', headers: {{'Authorization': 'Bearer ' + {js(token)}, "
                     f"'Content-Type': 'application/json'}}, body: JSON.stringify({{spec: {{}}}})}}).then((r) => r.status)")


def api_jobs(base, token):
    return api_get(base, token, "api/jobs?page_size=1000").get("jobs", [])


def set_file(page, selector, path):
    """Chooses `path` in the file input at `selector`, as a user picking it would (DOM.setFileInputFiles)."""
    r = page.send("Runtime.evaluate", expression=f"document.querySelector({js(selector)})")
    object_id = r.get("result", {}).get("objectId")
    if not object_id:
        raise Failure(f"no file input at {selector}")
    page.send("DOM.setFileInputFiles", files=[path], objectId=object_id)
    name = page.eval(f"(document.querySelector({js(selector)}).files[0] || {{}}).name || ''")
    if name != os.path.basename(path):
        raise Failure(f"the file input at {selector} holds {name!r}, not {os.path.basename(path)!r}")


def open_form(page, deadline):
    go(page, "#submit", deadline)
    wait_for("the form", lambda: page.eval("(document.getElementById('submit-form') || {dataset: {}}).dataset.ready") == "triaxial",
             deadline)


def refusal_at(page, field, deadline, what):
    """The refusal shown next to the input of `field` (none elsewhere), once there."""
    def shown():
        if page.eval("!!document.getElementById('notice')"):
            raise Failure(f"submitted, not refused: {what}")
        return page.eval(f"(document.querySelector('.refusal[data-for={js(field)}]') || {{}}).textContent")

    text = wait_for(f"the refusal next to {what}", shown, deadline)
    others = page.eval(f"[...document.querySelectorAll('.refusal')].filter((r) => r.dataset.for !== {js(field)} && r.textContent)"
                       ".map((r) => r.dataset.for + ': ' + r.textContent)")
    if others or page.eval("document.querySelector('#submit-form .form-error').textContent"):
        raise Failure(f"refusals elsewhere than at {what}: {others}")
    return text


def send_form(page):
    """Submits the form with no refusal left shown (the page clears them only once it has read the packing
    file, after the click returns), so a refusal seen after this is the new one."""
    page.eval("document.querySelectorAll('#submit-form .refusal, #submit-form .form-error').forEach((r) => { r.textContent = ''; })")
    click(page, "#submit-send")


def wait_submitted(page, deadline, what):
    """Waits for the start page's notice after a submission; a refusal shown instead fails at once."""
    def done():
        if page.eval("!!document.getElementById('notice')"):
            return True
        shown = page.eval("(() => { const f = document.getElementById('submit-form'); return f ? [...f.querySelectorAll("
                          "'.refusal, .form-error')].map((r) => r.textContent).filter(Boolean).join('; ') : ''; })()")
        if shown:
            raise Failure(f"{what} was refused: {shown}")
        return False
    wait_for(f"the start page after {what}", done, deadline)


def submit_refused(page, values, field, deadline, what, expect):
    """Fills `values`, submits, and expects the refusal next to `field` to contain `expect`; nothing stored."""
    fill(page, "submit-form", values)
    send_form(page)
    text = refusal_at(page, field, deadline, what)
    if expect not in text:
        raise Failure(f"the refusal next to {what} lacks {expect!r}: {text!r}")
    print(f"refusal next to {what}: {text}")
    return text


def submit_one(page, base, token, values, deadline):
    """Fills `values`, submits, and returns the one job the submission stored (the API's JSON)."""
    before = {j["id"] for j in api_jobs(base, token)}
    fill(page, "submit-form", values)
    send_form(page)
    wait_submitted(page, deadline, "the submission")
    new = [j for j in api_jobs(base, token) if j["id"] not in before and j["spec"]["kind"] == "JOB_KIND_TRIAXIAL"]
    if len(new) != 1:
        raise Failure(f"expected one new triaxial job, got {len(new)}")
    return new[0]


CYCLE_1 = {"atStrain": 0.01, "unloadToFraction": 0.5}  # --cycles 1:0.5 on the wire


def first_job_row(page):
    return page.eval("(() => { const r = document.querySelector('table.jobs tr[data-job-id]'); return r ? r.dataset.jobId : ''; })()")


def use_token(page, base, token, deadline):
    page.send("Page.navigate", url=f"{base}#token={token}")
    wait_for("the start page", lambda: page.eval("!!document.getElementById('jobs') && document.body.dataset.maySubmit !== undefined"),
             deadline)


# The fields of a small, fast job (tests/service_fixture.hpp's kSmall), as demctl flags in its units.
SMALL = {"--model": "1R", "--ang": "0", "--elements": "100", "--ec": "10", "--phi": "30", "--growth-rate": "1e-3",
         "--final-strain": "0.5", "--inertial-number": "5e-3"}


def run_act(opts, page, base, deadline):
    # A read token: no submit link, no form, no cancel button; the API refuses its POST (403).
    use_token(page, base, opts.read_token, deadline)
    wait_for("the read token's start page", lambda: page.eval("document.body.dataset.maySubmit") == "false", deadline)
    if page.eval("!!document.getElementById('submit-link')"):
        raise Failure("a read token sees the submit link")
    go(page, "#submit", deadline)
    wait_for("the read token's refusal of the form", lambda: page.eval("!!document.querySelector('.not-allowed')"), deadline)
    if page.eval("!!document.getElementById('submit-form')"):
        raise Failure("a read token sees the submit form")
    status = page_post_status(page, "/api/jobs", opts.read_token)
    if status != 403:
        raise Failure(f"the API answered a read token's POST /api/jobs with {status}, not 403")
    print("read token: no submit link, no form, POST /api/jobs refused with 403")

    # A submit token: the form, with GetDefaults' values in demctl's units.
    use_token(page, base, opts.token, deadline)
    wait_for("the submit link", lambda: page.eval("!!document.getElementById('submit-link')"), deadline)
    click(page, "#submit-link")
    wait_for("the form's defaults", lambda: page.eval("(document.getElementById('submit-form') || {dataset: {}}).dataset.ready") == "triaxial",
             deadline)
    defaults = api_get(base, opts.token, "api/defaults?kind=triaxial")["job"]
    shown_ec = page.eval("document.querySelector('#submit-form input[name=\"--ec\"]').value")
    if abs(float(shown_ec) * 1e6 - float(defaults["material"]["contactModulusPa"])) > 1e-6 * float(defaults["material"]["contactModulusPa"]):
        raise Failure(f"--ec shows {shown_ec} MPa, the defaults say {defaults['material']['contactModulusPa']} Pa")
    before = {j["id"] for j in api_jobs(base, opts.token)}

    # A bad value: the server's refusal next to the field it names, nothing stored.
    fill(page, "submit-form", dict(SMALL, **{"--rd": "50", "--sigma3": "-5"}))
    click(page, "#submit-send")
    refusal = "document.querySelector('.refusal[data-for=\"sigma3_pa\"]').textContent"
    text = wait_for("the refusal next to --sigma3", lambda: page.eval(refusal), deadline)
    if "sigma3_pa" not in text:
        raise Failure(f"the refusal next to --sigma3 is not the server's: {text!r}")
    others = page.eval("[...document.querySelectorAll('.refusal')].filter((r) => r.dataset.for !== 'sigma3_pa' && r.textContent).length")
    if others:
        raise Failure(f"{others} other fields show a refusal")
    if {j["id"] for j in api_jobs(base, opts.token)} != before:
        raise Failure("a refused job was stored")
    print(f"refusal next to --sigma3: {text}")
    if opts.screenshot:
        size = screenshot(page, opts.screenshot)
        print(f"screenshot of the form with the refusal: {opts.screenshot} ({size} bytes)")

    # The job: submitted, then first on the start page (newest first).
    fill(page, "submit-form", {"--sigma3": "20"})
    click(page, "#submit-send")
    wait_for("the start page after the submission", lambda: page.eval("!!document.getElementById('notice')"), deadline)
    jobs = api_jobs(base, opts.token)
    new = [j for j in jobs if j["id"] not in before and j["spec"]["kind"] == "JOB_KIND_TRIAXIAL"]
    if len(new) != 1:
        raise Failure(f"expected one new triaxial job, got {len(new)}")
    job = new[0]
    if job["spec"]["sigma3Pa"] != 20000 or job["spec"]["rd"] != 0.5 or job["spec"]["sample"]["elements"] != 100:
        raise Failure(f"the job is not what the form said (units): {job['spec']}")
    newest = max(int(j["id"]) for j in jobs)
    wait_for("the newest job first on the start page", lambda: first_job_row(page) == str(newest), deadline)
    print(f"submitted job {job['id']} from the form (sigma3 20 kPa, rd 50 %); the list starts with job {newest}")

    run_act_cycles_and_snapshots(opts, page, base, deadline)

    # A sweep: --sigma3 as a list; --cycles and --snapshots one list each, for every job.
    open_form(page, deadline)
    page.eval("document.getElementById('submit-sweep').checked = true")
    page.eval(f"document.getElementById('sweep-name').value = {js(opts.form_sweep)}")
    sweep = {**SMALL, "--rd": "50", "--sigma3": "20,30", "--final-strain": "2", "--cycles": "1:0.5,1.5", "--snapshots": "0,1"}
    submit_refused(page, {**sweep, "--cycles": "1;1.5"}, "triaxial.cycles", deadline, "--cycles in a sweep",
                   "--cycles = 1;1.5: allowed one cycle list AT[:FRACTION],... used by every job")
    fill(page, "submit-form", sweep)
    send_form(page)
    wait_submitted(page, deadline, "the sweep")
    swept = api_get(base, opts.token, f"api/sweeps/{opts.form_sweep}").get("jobs", [])
    if sorted(j["spec"]["sigma3Pa"] for j in swept) != [20000, 30000]:
        raise Failure(f"the sweep's jobs: {[j['spec']['sigma3Pa'] for j in swept]}")
    for j in swept:
        t = j["spec"]["triaxial"]
        if t["cycles"] != [CYCLE_1, {"atStrain": 0.015, "unloadToFraction": 0.5}] or t["snapshotStrains"] != [0, 0.01]:
            raise Failure(f"sweep job {j['id']}: cycles {t['cycles']}, snapshots {t['snapshotStrains']} (not split, not swept?)")
    wait_for("the sweep on the start page", lambda: page.eval(f"!!document.querySelector('tr[data-sweep={js(opts.form_sweep)}]')"),
             deadline)
    print(f"sweep {opts.form_sweep}: jobs {[j['id'] for j in swept]}, each with both cycles and both snapshots")

    run_act_packing(opts, page, base, deadline)

    # A cancel from the job's view.
    go(page, f"#job/{job['id']}", deadline)
    wait_for("the cancel button", lambda: visible(page, "button.cancel"), deadline)
    page.eval("window.confirm = () => true")
    click(page, "button.cancel")
    wait_for("the job to show cancelled", lambda: page.eval("(document.querySelector('main h2') || {dataset: {}}).dataset.state") == "cancelled", deadline)
    if state_name(api_job(base, opts.token, job["id"])["state"]) != "cancelled":
        raise Failure("the API does not say cancelled")
    print(f"cancelled job {job['id']} from its view")
    err = page_error(page)
    if err:
        raise Failure(f"the page shows an error: {err}")

    # The read token again: the job's view has no cancel button.
    use_token(page, base, opts.read_token, deadline)
    go(page, f"#job/{swept[0]['id']}", deadline)
    wait_for("the job view", lambda: page.eval("(document.querySelector('main h2') || {dataset: {}}).dataset.state") not in (None, ""), deadline)
    if visible(page, "button.cancel"):
        raise Failure("a read token sees a cancel button")
    print("read token: no cancel button")


def run_act_cycles_and_snapshots(opts, page, base, deadline):
    """--cycles and --snapshots: refusals next to their inputs (the server's, the form's), then the wire values."""
    open_form(page, deadline)
    before = {j["id"] for j in api_jobs(base, opts.token)}
    job = dict(SMALL, **{"--rd": "50", "--sigma3": "20", "--final-strain": "2", "--cycles": "1:0.5", "--snapshots": "0,1",
                         "--rd-at": "sigma3"})
    submit_refused(page, dict(job, **{"--rd-at": "after"}), "rd_at", deadline,
                   "--rd-at (not a name, the form's)", "--rd-at = after: allowed prepared, sigma3")
    submit_refused(page, dict(job, **{"--cycles": "1:0.5,0.5:0.5"}), "triaxial.cycles", deadline,
                   "--cycles (not ascending, the server's)", "triaxial.cycles[1].at_strain")
    submit_refused(page, dict(job, **{"--cycles": "1:x"}), "triaxial.cycles", deadline,
                   "--cycles (not a number, the form's)", "--cycles = 1:x: allowed a list AT[:FRACTION],...")
    submit_refused(page, dict(job, **{"--snapshots": "1,0"}), "triaxial.snapshot_strains", deadline,
                   "--snapshots (not ascending, the server's)", "triaxial.snapshot_strains[1]")
    submit_refused(page, dict(job, **{"--snapshots": "0,1,"}), "triaxial.snapshot_strains", deadline,
                   "--snapshots (a trailing comma, the form's)", "(an empty item at the end)")
    if {j["id"] for j in api_jobs(base, opts.token)} != before:
        raise Failure("a refused job was stored")
    stored = submit_one(page, base, opts.token, job, deadline)
    t = stored["spec"]["triaxial"]
    if t["cycles"] != [CYCLE_1] or t["snapshotStrains"] != [0, 0.01] or t["finalStrain"] != 0.02:
        raise Failure(f"job {stored['id']}: cycles {t['cycles']}, snapshots {t['snapshotStrains']}, final strain {t['finalStrain']}")
    if stored["spec"].get("rdAt") != "RD_AT_SIGMA3":
        raise Failure(f"job {stored['id']}: rdAt {stored['spec'].get('rdAt')!r}, --rd-at sigma3 given")
    print(f"job {stored['id']} from the form: cycles {t['cycles']}, snapshot strains {t['snapshotStrains']}, rd at sigma3")


def run_act_packing(opts, page, base, deadline):
    """--packing: a file chosen in the form goes with the job (no --rd then); one over the body limit is refused there."""
    open_form(page, deadline)
    set_file(page, '#submit-form input[name="--packing"]', opts.packing_file)
    job = dict(SMALL, **{"--sigma3": "20"})
    submit_refused(page, dict(job, **{"--rd": "50"}), "rd", deadline, "--rd with --packing",
                   "--rd = 50: allowed no --rd with --packing (the packing is sheared as it is)")
    stored = submit_one(page, base, opts.token, dict(job, **{"--rd": ""}), deadline)
    spec = stored["spec"]
    name = os.path.basename(opts.packing_file)
    if spec["packingName"] != name or spec["rd"] != 0 or spec["sigma3Pa"] != 20000:
        raise Failure(f"job {stored['id']}: packing name {spec['packingName']!r}, rd {spec['rd']}, sigma3 {spec['sigma3Pa']}")
    print(f"job {stored['id']} from packing {name} (the test reads its text back through GetJob)")

    open_form(page, deadline)
    before = {j["id"] for j in api_jobs(base, opts.token)}
    set_file(page, '#submit-form input[name="--packing"]', opts.too_big_packing_file)
    submit_refused(page, job, "packing", deadline, "--packing (over the body limit)", "packing = a request of ")
    if {j["id"] for j in api_jobs(base, opts.token)} != before:
        raise Failure("a refused job was stored")


def run_campaign(opts, page, base, deadline):
    # The experiment (imported by the test) gets a campaign started from the browser.
    use_token(page, base, opts.token, deadline)
    start = f"tr[data-experiment={js(opts.experiment)}] a.start-campaign"
    wait_for("the experiment's start-campaign link", lambda: page.eval(f"!!document.querySelector({js(start)})"), deadline)
    click(page, start)
    wait_for("the campaign form", lambda: page.eval("(document.getElementById('campaign-form') || {dataset: {}}).dataset.ready") == "true",
             deadline)
    defaults = api_get(base, opts.token, "api/defaults?kind=triaxial")["campaign"]["settings"]
    shown_budget = page.eval("document.querySelector('#campaign-form input[name=\"--budget\"]').value")
    if int(shown_budget) != int(defaults["budget"]):
        raise Failure(f"--budget shows {shown_budget}, the defaults say {defaults['budget']}")
    # A refusal next to its field, then the campaign.
    fill(page, "campaign-form", {"--candidates": "-1", "--budget": "2", "--elements": "100", "--growth-rate": "1e-3"})
    click(page, "#campaign-send")
    refusal = "document.querySelector('.refusal[data-for=\"settings.candidates_per_round\"]').textContent"
    text = wait_for("the refusal next to --candidates", lambda: page.eval(refusal), deadline)
    print(f"refusal next to --candidates: {text}")
    fill(page, "campaign-form", {"--candidates": "1"})
    click(page, "#campaign-send")
    wait_for("the campaign view", lambda: page.eval("location.hash").startswith("#campaign/"), deadline)
    cid = page.eval("location.hash").split("/")[1]
    campaign = api_get(base, opts.token, f"api/campaigns/{cid}")
    if campaign["spec"]["settings"]["budget"] != 2 or campaign["spec"]["base"]["sample"]["elements"] != 100:
        raise Failure(f"the campaign is not what the form said: {campaign['spec']}")
    run_campaign_view(opts, page, base, deadline, cid, can_cancel=True)
    # A read token: the same view, no cancel button.
    use_token(page, base, opts.read_token, deadline)
    go(page, f"#campaign/{cid}", deadline)
    wait_for("the campaign view", lambda: page.eval("(document.querySelector('main h2') || {dataset: {}}).dataset.state") == "cancelled", deadline)
    if visible(page, "button.cancel") or page.eval("!!document.querySelector('a.start-campaign')"):
        raise Failure("a read token sees a campaign action")
    status = page_post_status(page, "/api/campaigns", opts.read_token)
    if status != 403:
        raise Failure(f"the API answered a read token's POST /api/campaigns with {status}, not 403")
    print("read token: no campaign actions, POST /api/campaigns refused with 403")
    if opts.several_campaign:
        run_several_experiments_view(opts, page, base, deadline, opts.several_campaign)


def run_several_experiments_view(opts, page, base, deadline, cid):
    """A campaign on several experiments (issue 21 part 6): its experiments table (each one's name as
    the API has them), the steps' per-experiment column, each candidate's per-experiment cell, and
    every experiment's curve in the plot's legend."""
    api = api_get(base, opts.read_token, f"api/campaigns/{cid}")
    names = [x["name"] for x in api.get("experiments", [])]
    if len(names) < 2:
        raise Failure(f"campaign {cid} is not on several experiments: {names}")
    go(page, f"#campaign/{cid}", deadline)
    rows = "[...document.querySelectorAll('table.campaign-experiments tr[data-experiment]')].map((r) => r.dataset.experiment)"
    wait_for("the campaign's experiments table", lambda: page.eval(rows) == names, deadline)
    title = page.eval("document.querySelector('main h2').textContent")
    if "experiments " + ", ".join(names) not in title:
        raise Failure(f"the title does not name the experiments: {title!r}")
    heads = page.eval("[...document.querySelectorAll('table.steps th')].map((th) => th.textContent)")
    if "per experiment (reached / target)" not in heads:
        raise Failure(f"the steps table has no per-experiment column: {heads}")
    cells = "[...document.querySelectorAll('table.candidates td.per-experiment')].map((td) => td.textContent)"
    shown = wait_for("each candidate's per-experiment cell", lambda: page.eval(cells), deadline)
    if any(not all(n + ": " in c for n in names) for c in shown):
        raise Failure(f"a candidate's cell does not name every experiment: {shown}")
    legend = "[...document.querySelectorAll('.legend span')].map((s) => s.textContent)"
    wait_for("every experiment's curve in the legend",
             lambda: all(("experiment " + n) in page.eval(legend) for n in names), deadline)
    err = page_error(page)
    if err:
        raise Failure(f"the campaign view shows an error: {err}")
    print(f"campaign {cid}: {len(names)} experiments shown ({', '.join(names)}), {len(shown)} candidates with each one's value")


def run_campaign_view(opts, page, base, deadline, cid, can_cancel):
    """The campaign view: its state, its candidates as the API has them, the experiment's curve, cancel."""
    title = "(document.querySelector('main h2') || {dataset: {}}).dataset.state"
    wait_for("the campaign's state", lambda: page.eval(title) == "running", deadline)
    rows = "document.querySelectorAll('table.candidates tr[data-job-id]').length"
    n = wait_for("the first round's candidates", lambda: page.eval(rows), deadline)
    api_candidates = len(api_get(base, opts.token, f"api/campaigns/{cid}").get("candidates", []))
    wait_for("the candidates the API has", lambda: page.eval(rows) >= api_candidates, deadline)
    series = "Number((document.querySelector('[data-plot=\"q\"]') || {dataset: {}}).dataset.series || 0)"
    wait_for("the experiment's curve in the q-eps1 plot", lambda: page.eval(series) >= 1, deadline)
    wait_for("the experiment in the legend",
             lambda: page.eval("[...document.querySelectorAll('.legend span')].some((s) => s.textContent.startsWith('experiment'))"),
             deadline)
    # The steps table (issue 21): one row per step the API has, each with its interval cell (a running
    # step without one shows a dash; a finished one its value +- interval or why there is none).
    api_steps = api_get(base, opts.token, f"api/campaigns/{cid}").get("steps", [])
    step_rows = "document.querySelectorAll('table.steps tr[data-step]').length"
    wait_for("the steps the API has", lambda: page.eval(step_rows) >= len(api_steps) and page.eval(step_rows) >= 1, deadline)
    cells = page.eval("[...document.querySelectorAll('table.steps td.interval')].map((td) => td.textContent)")
    if not cells or any(not c for c in cells):
        raise Failure(f"a step without its interval cell: {cells}")
    print(f"campaign {cid}: running, {page.eval(rows)} candidates, the experiment's curve drawn")
    if opts.screenshot:
        size = screenshot(page, opts.screenshot)
        print(f"screenshot of the campaign view: {opts.screenshot} ({size} bytes)")
    if can_cancel:
        wait_for("the cancel button", lambda: visible(page, "button.cancel"), deadline)
        page.eval("window.confirm = () => true")
        click(page, "button.cancel")
        wait_for("the campaign to show cancelled", lambda: page.eval(title) == "cancelled", deadline)
        if api_get(base, opts.token, f"api/campaigns/{cid}")["state"] != "CAMPAIGN_STATE_CANCELLED":
            raise Failure("the API does not say cancelled")
        print(f"campaign {cid} cancelled from its view")
    err = page_error(page)
    if err:
        raise Failure(f"the campaign view shows an error: {err}")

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
        if opts.mode == "act":
            run_act(opts, page, base, deadline)
            return 0
        if opts.mode == "campaign":
            run_campaign(opts, page, base, deadline)
            return 0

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
    p.add_argument("--mode", choices=["watch", "act", "campaign"], default="watch",
                   help="watch: a running job and a sweep (--job); act: the form, a sweep, a cancel and roles "
                        "(--token a submit token, --read-token); campaign: start one on --experiment, its view")
    p.add_argument("--read-token", default="", help="act, campaign: a token with the read role only")
    p.add_argument("--form-sweep", default="form-sweep", help="act: the name of the sweep submitted from the form")
    p.add_argument("--experiment", default="", help="campaign: an imported experiment")
    p.add_argument("--several-campaign", type=int, default=0,
                   help="campaign: a campaign on several experiments whose view is checked too")
    p.add_argument("--packing-file", default="", help="act: a small valid packing to submit a job from")
    p.add_argument("--too-big-packing-file", default="", help="act: a packing over the server's body limit")
    p.add_argument("--job", type=int, default=0)
    p.add_argument("--screenshot", default="")
    p.add_argument("--sweep", default="")
    p.add_argument("--sweep-screenshot", default="")
    p.add_argument("--sweep-curves", type=int, default=1, help="curves the sweep view must overlay")
    p.add_argument("--timeout", type=float, default=240, help="for everything, in seconds")
    opts = p.parse_args()
    if opts.mode == "watch" and not (opts.job and opts.screenshot):
        p.error("--mode watch needs --job and --screenshot")
    if opts.mode != "watch" and not (opts.token and opts.read_token):
        p.error(f"--mode {opts.mode} needs --token (submit) and --read-token")
    if opts.mode == "act" and not (opts.packing_file and opts.too_big_packing_file):
        p.error("--mode act needs --packing-file and --too-big-packing-file")
    if opts.mode == "campaign" and not opts.experiment:
        p.error("--mode campaign needs --experiment")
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
