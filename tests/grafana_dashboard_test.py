#!/usr/bin/python3
"""The Grafana dashboard of deploy/grafana/ against the /metrics dem-server really exports (CTest
grafana_dashboard; Debian's python3 with python3-yaml).

1. The files parse: the dashboard JSON (panels, each with PromQL targets, a `datasource` variable
   of type prometheus that every panel, target and query variable uses, whose default is the uid of
   the provisioned datasource), the dashboard and datasource provisioning YAML and the example
   Prometheus scrape configuration.
2. Every PromQL expression (panel targets and query variables) is tokenized; every identifier is
   classified as a metric name, a label name, a function, an aggregation operator or a keyword, and
   anything it cannot classify fails the test (a `{__name__=...}` selector, an unknown function, a
   bare word inside a label list, ...).
3. A real dem-server with --tokens and --http on 127.0.0.1 (ephemeral ports) is scraped: /metrics
   refuses a scrape without a token and answers with the read token. A small triaxial job is run by
   a real dem-worker until every family has a series (dem_worker_sphere_steps_per_second has none
   until a worker reported twice), so that every family's labels are seen.
4. Every metric the dashboard queries is a family /metrics exports (histogram and summary
   _bucket/_sum/_count map to their family), every label it matches, groups by or puts in a legend
   is one of the family's labels (or Prometheus' target labels job and instance), and every family
   /metrics exports is on the dashboard. Renaming a metric or a label on either side fails here.

Every process it starts dies with it (PR_SET_PDEATHSIG) and is killed and reaped at the end; every
wait polls with a deadline.

Usage: grafana_dashboard_test.py --dem-server PATH --dem-worker PATH --demctl PATH --grafana-dir DIR
       grafana_dashboard_test.py --static-only --grafana-dir DIR   (1 and 2 only: deploy/check.sh)
"""
import argparse
import ctypes
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request

import yaml

# --------------------------------------------------------------------------------------------
# PromQL

# Prometheus 2.x/3.x functions (promql/parser/functions.go).
FUNCTIONS = {
    "abs", "absent", "absent_over_time", "acos", "acosh", "asin", "asinh", "atan", "atanh", "avg_over_time",
    "ceil", "changes", "clamp", "clamp_max", "clamp_min", "cos", "cosh", "count_over_time", "days_in_month",
    "day_of_month", "day_of_week", "day_of_year", "deg", "delta", "deriv", "double_exponential_smoothing", "exp",
    "floor", "histogram_avg", "histogram_count", "histogram_fraction", "histogram_quantile", "histogram_stddev",
    "histogram_stdvar", "histogram_sum", "holt_winters", "hour", "idelta", "increase", "irate", "label_join",
    "label_replace", "last_over_time", "ln", "log10", "log2", "mad_over_time", "max_over_time", "min_over_time",
    "minute", "month", "pi", "predict_linear", "present_over_time", "quantile_over_time", "rad", "rate", "resets",
    "round", "scalar", "sgn", "sin", "sinh", "sort", "sort_by_label", "sort_by_label_desc", "sort_desc", "sqrt",
    "stddev_over_time", "stdvar_over_time", "sum_over_time", "tan", "tanh", "time", "timestamp", "vector", "year",
}
AGGREGATIONS = {"sum", "min", "max", "avg", "group", "stddev", "stdvar", "count", "count_values", "bottomk", "topk",
                "quantile", "limitk", "limit_ratio"}
GROUPING = {"by", "without", "on", "ignoring", "group_left", "group_right"}  # followed by a label list
BINARY_KEYWORDS = {"and", "or", "unless", "atan2", "bool"}
NUMBER_WORDS = {"inf", "nan"}  # case-insensitive
MATCH_OPS = {"=", "!=", "=~", "!~"}
BINARY_OPS = {"+", "-", "*", "/", "%", "^", "==", "!=", ">", "<", ">=", "<="}
# Prometheus adds these to every series it scrapes (the scrape job and the target's address).
TARGET_LABELS = {"job", "instance"}
# Grafana's own variables (https://grafana.com/docs/grafana/latest/dashboards/variables/add-template-variables/).
GRAFANA_BUILTINS = {"__rate_interval", "__interval", "__interval_ms", "__range", "__range_s", "__range_ms",
                    "__dashboard", "__from", "__to", "__org", "__user", "__timeFilter"}

DURATION = r"(?:\d+(?:ms|[smhdwy]))+"
VARIABLE = r"\$\{[A-Za-z_][A-Za-z0-9_]*(?::[A-Za-z]+)?\}|\$[A-Za-z_][A-Za-z0-9_]*"
TOKEN = re.compile(r"""
    (?P<ws>\s+)
  | (?P<comment>\#[^\n]*)
  | (?P<string>"(?:[^"\\\n]|\\.)*"|'(?:[^'\\\n]|\\.)*'|`[^`]*`)
  | (?P<var>""" + VARIABLE + r""")
  | (?P<range>\[[^\[\]]*\])
  | (?P<duration>""" + DURATION + r""")(?![A-Za-z0-9_.])
  | (?P<number>0[xX][0-9a-fA-F]+|(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)(?![A-Za-z0-9_])
  | (?P<ident>[A-Za-z_:][A-Za-z0-9_:]*)
  | (?P<op>==|!=|>=|<=|=~|!~|[-+*/%^=<>(){},@])
""", re.VERBOSE)
RANGE_BODY = re.compile(r"^\[\s*(?:" + DURATION + "|" + VARIABLE + r")\s*(?::\s*(?:" + DURATION + "|" + VARIABLE +
                        r")?\s*)?\]$")


class PromQLError(Exception):
    pass


def tokenize(expr):
    tokens, pos = [], 0
    while pos < len(expr):
        m = TOKEN.match(expr, pos)
        if not m:
            raise PromQLError(f"cannot tokenize at {pos}: {expr[pos:pos + 20]!r}")
        if m.lastgroup not in ("ws", "comment"):
            tokens.append((m.lastgroup, m.group(), pos))
        pos = m.end()
    return tokens


class Refs:
    """What one expression refers to."""

    def __init__(self):
        self.metrics = set()        # metric names
        self.matchers = set()       # (metric, label) of label matchers
        self.grouping = set()       # labels of by/without/on/ignoring/group_left/group_right lists
        self.variables = set()      # Grafana variables ($job, ${instance}, $__rate_interval)


def variable_name(text):
    return text.strip("${}").split(":")[0]


def analyze(expr, refs=None):
    """Classifies every token of a PromQL expression; raises PromQLError on anything it cannot."""
    refs = refs or Refs()
    tokens = tokenize(expr)
    if not tokens:
        raise PromQLError("empty expression")
    stack = []  # "(" call/paren, "labels" (a grouping list), "{" (a selector, with its metric)
    selector_metric = None
    i = 0

    def peek(k=1):
        return tokens[i + k] if i + k < len(tokens) else (None, None, len(expr))

    while i < len(tokens):
        kind, text, pos = tokens[i]
        where = f"at {pos} ({text!r})"
        top = stack[-1] if stack else None
        if kind == "var":
            refs.variables.add(variable_name(text))
            if top == "{" or top == "labels":
                raise PromQLError(f"a variable where a label name belongs {where}")
        elif kind == "range":
            if not RANGE_BODY.match(text):
                raise PromQLError(f"not a range or subquery {where}")
            for v in re.findall(VARIABLE, text):
                refs.variables.add(variable_name(v))
        elif kind == "string":
            if top == "{":
                prev = tokens[i - 1][1] if i > 0 else None
                if prev not in MATCH_OPS:
                    raise PromQLError(f"a string that is no label matcher's value {where} (quoted metric names are not "
                                      "classified)")
            for v in re.findall(VARIABLE, text):
                refs.variables.add(variable_name(v))
        elif kind in ("number", "duration"):
            if top in ("{", "labels"):
                raise PromQLError(f"a number inside a label list {where}")
            if kind == "duration" and (i == 0 or tokens[i - 1][1] not in ("offset", "-")):
                raise PromQLError(f"a duration outside a range or offset {where}")
        elif kind == "ident":
            nxt = peek()
            low = text.lower()
            if top == "{":
                if nxt[1] not in MATCH_OPS:
                    raise PromQLError(f"{text!r} in a selector is not followed by a matcher {where}")
                if text == "__name__":
                    raise PromQLError(f"a __name__ matcher selects metrics this test cannot name {where}")
                if selector_metric is None:
                    raise PromQLError(f"a selector without a metric name {where}")
                refs.matchers.add((selector_metric, text))
            elif top == "labels":
                if nxt[1] not in (",", ")"):
                    raise PromQLError(f"label list entry {text!r} followed by {nxt[1]!r} {where}")
                refs.grouping.add(text)
            elif text in GROUPING:
                prev = tokens[i - 1] if i > 0 else (None, None, 0)
                if text in ("by", "without"):
                    placed = prev[1] in AGGREGATIONS or prev[1] == ")"
                elif text in ("on", "ignoring"):
                    placed = prev[1] in BINARY_OPS or prev[1] in BINARY_KEYWORDS
                else:
                    placed = prev[1] == ")"  # after on (...) / ignoring (...)
                if not placed:
                    raise PromQLError(f"{text!r} where no aggregation or binary operator takes it {where}")
                if nxt[1] != "(" and text not in ("group_left", "group_right"):
                    raise PromQLError(f"{text!r} without its label list {where}")
                if nxt[1] == "(":
                    stack.append("labels")
                    i += 1
            elif text in BINARY_KEYWORDS or low in NUMBER_WORDS:
                pass  # a or (b), x > bool 1, Inf
            elif text == "offset":
                if nxt[0] != "duration" and not (nxt[1] == "-" and peek(2)[0] == "duration"):
                    raise PromQLError(f"offset without a duration {where}")
            elif nxt[1] == "(":
                if text not in FUNCTIONS and text not in AGGREGATIONS:
                    raise PromQLError(f"unknown function {text!r} {where}")
            elif text in AGGREGATIONS and nxt[1] in ("by", "without"):
                pass  # sum by (x) (...)
            elif text in FUNCTIONS or text in AGGREGATIONS:
                raise PromQLError(f"{text!r} used as a metric name {where}")
            else:
                refs.metrics.add(text)
                if nxt[1] == "{":
                    selector_metric = text
        elif kind == "op":
            if text == "(":
                stack.append("(")
            elif text == "{":
                if i == 0 or tokens[i - 1][0] != "ident" or tokens[i - 1][1] not in refs.metrics:
                    raise PromQLError(f"a selector without a metric name {where}")
                stack.append("{")
            elif text in (")", "}"):
                want = "{" if text == "}" else ("(", "labels")
                if not stack or stack[-1] not in want:
                    raise PromQLError(f"unbalanced {text!r} {where}")
                stack.pop()
                if text == "}":
                    selector_metric = None
            elif text == "@":
                raise PromQLError(f"the @ modifier is not classified {where}")
            elif top == "{" and text not in MATCH_OPS and text != ",":
                raise PromQLError(f"{text!r} inside a selector {where}")
            elif top == "labels" and text != ",":
                raise PromQLError(f"{text!r} inside a label list {where}")
        i += 1
    if stack:
        raise PromQLError(f"unclosed {stack[-1]!r}")
    return refs


def analyze_variable_query(query, refs):
    """Grafana's Prometheus variable queries: label_values(...), query_result(...), label_names()."""
    q = query.strip()
    m = re.fullmatch(r"label_values\((.*),\s*([A-Za-z_][A-Za-z0-9_]*)\s*\)", q, re.S)
    if m:
        analyze(m.group(1), refs)
        for metric in list(refs.metrics):
            refs.matchers.add((metric, m.group(2)))
        return
    m = re.fullmatch(r"query_result\((.*)\)", q, re.S)
    if m:
        analyze(m.group(1), refs)
        return
    raise PromQLError(f"variable query {q!r}: only label_values(SELECTOR, LABEL) and query_result(EXPR) are classified")


# --------------------------------------------------------------------------------------------
# The Prometheus text format

SAMPLE = re.compile(r'([a-zA-Z_:][a-zA-Z0-9_:]*)(?:\{((?:[a-zA-Z_][a-zA-Z0-9_]*="(?:[^"\\]|\\.)*",?)*)\})? (\S+)'
                    r'(?: -?\d+)?')
LABEL = re.compile(r'([a-zA-Z_][a-zA-Z0-9_]*)="(?:[^"\\]|\\.)*"')
SUFFIXES = {"histogram": ("_bucket", "_sum", "_count", "_created"), "summary": ("_sum", "_count", "_created"),
            "counter": ("_created",)}


def family_of(name, types):
    if name in types:
        return name
    for suffix in ("_bucket", "_sum", "_count", "_created"):
        base = name[: -len(suffix)] if name.endswith(suffix) else None
        if base and suffix in SUFFIXES.get(types.get(base, ""), ()):
            return base
    return None


def parse_exposition(text, types, labels, series):
    """Strict enough to catch malformed output; fills family -> type, family -> label names seen,
    family -> number of samples."""
    if not text.endswith("\n"):
        raise AssertionError("/metrics does not end with a newline")
    helped = set()
    for line in text.splitlines():
        if line.startswith("# HELP "):
            helped.add(line.split(" ")[2])
        elif line.startswith("# TYPE "):
            parts = line.split(" ")
            if len(parts) != 4 or parts[3] not in ("gauge", "counter", "histogram", "summary", "untyped"):
                raise AssertionError(f"bad # TYPE line: {line!r}")
            if parts[2] not in helped:
                raise AssertionError(f"# TYPE before # HELP: {line!r}")
            types[parts[2]] = parts[3]
            labels.setdefault(parts[2], set())
            series.setdefault(parts[2], 0)
        elif line.startswith("#"):
            continue
        else:
            m = SAMPLE.fullmatch(line)
            if not m:
                raise AssertionError(f"not a line of the text format: {line!r}")
            family = family_of(m.group(1), types)
            if family is None:
                raise AssertionError(f"a sample without # TYPE: {line!r}")
            float(m.group(3))
            labels[family].update(LABEL.findall(m.group(2) or ""))
            series[family] += 1


# --------------------------------------------------------------------------------------------
# Processes

libc = ctypes.CDLL(None, use_errno=True)


def die_with_parent():
    libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG: the child dies if this test is killed


class Processes:
    def __init__(self):
        self.procs = []

    def start(self, args, out, err):
        with open(out, "wb") as o, open(err, "wb") as e:
            p = subprocess.Popen(args, stdout=o, stderr=e, stdin=subprocess.DEVNULL, preexec_fn=die_with_parent)
        self.procs.append(p)
        return p

    def stop_all(self):
        for p in reversed(self.procs):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
                try:
                    p.wait(timeout=15)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()


def poll_until(what, deadline_s, interval=0.2):
    end = time.monotonic() + deadline_s
    while True:
        value = what()
        if value or time.monotonic() >= end:
            return value
        time.sleep(interval)


def read(path):
    with open(path, encoding="utf-8", errors="replace") as f:
        return f.read()


def http_get(url, token=None, timeout=10):
    req = urllib.request.Request(url, headers={"Authorization": f"Bearer {token}"} if token else {})
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return r.status, r.headers.get("Content-Type", ""), r.read().decode()
    except urllib.error.HTTPError as e:
        return e.code, e.headers.get("Content-Type", ""), e.read().decode()


# The job kLong of tests/service_fixture.hpp: long enough that its worker reports many times.
LONG_JOB = ["--model", "1R", "--ang", "0", "--elements", "1000", "--ec", "10", "--phi", "30", "--growth-rate", "1e-3",
            "--rd", "50", "--sigma3", "20", "--n-min", "0.42", "--n-max", "0.47", "--final-strain", "5",
            "--inertial-number", "6.7e-5"]
WORKER = "grafana-test-worker"


def scrape_server(args, tmp, errors):
    """dem-server (and a dem-worker running one job) scraped until every family has a series:
    family -> type, family -> labels seen, family -> most series in one scrape."""
    tokens = {"read": "read-" + os.urandom(16).hex(), "submit": "submit-" + os.urandom(16).hex(),
              "worker": "worker-" + os.urandom(16).hex()}
    token_file = os.path.join(tmp, "tokens")
    with open(token_file, "w") as f:
        f.write(f"prometheus read {tokens['read']}\nalice submit {tokens['submit']}\nw1 worker {tokens['worker']}\n")
    os.chmod(token_file, 0o600)
    for role, token in tokens.items():
        with open(os.path.join(tmp, role + ".token"), "w") as f:
            f.write(token + "\n")
        os.chmod(os.path.join(tmp, role + ".token"), 0o600)

    procs = Processes()
    try:
        out, err = os.path.join(tmp, "server.out"), os.path.join(tmp, "server.err")
        server = procs.start([args.dem_server, "--listen", "127.0.0.1:0", "--db", os.path.join(tmp, "dem.db"),
                              "--http", "127.0.0.1:0", "--tokens", token_file], out, err)
        dash = "dem-server dashboard on http://"
        poll_until(lambda: dash in read(out) or server.poll() is not None, 30)
        text = read(out)
        if dash not in text:
            raise AssertionError(f"dem-server did not start: {text}{read(err)}")
        grpc_address = re.search(r"dem-server listening on (\S+)", text).group(1)
        base = "http://" + re.search(re.escape(dash) + r"([^/\s]+)/", text).group(1)

        status, _, body = http_get(base + "/metrics")
        if status != 401:
            errors.append(f"/metrics without a token: HTTP {status}, expected 401 (prometheus.yml sends one)")
        types, labels, series = {}, {}, {}
        status, ctype, body = http_get(base + "/metrics", tokens["read"])
        if status != 200 or not ctype.startswith("text/plain; version=0.0.4"):
            raise AssertionError(f"/metrics with the read token: HTTP {status} {ctype}: {body[:300]}")
        parse_exposition(body, types, labels, series)
        idle = dict(series)

        # A job and a worker: the per-worker family gets its series.
        submit = subprocess.run([args.demctl, "submit", "triaxial", *LONG_JOB, "--server", grpc_address,
                                 "--token-file", os.path.join(tmp, "submit.token")],
                                capture_output=True, text=True, timeout=60, preexec_fn=die_with_parent)
        if submit.returncode != 0:
            raise AssertionError(f"demctl submit: exit {submit.returncode}: {submit.stderr}")
        procs.start([args.dem_worker, "--server", grpc_address, "--threads", "1", "--name", WORKER, "--token-file",
                     os.path.join(tmp, "worker.token"), "--checkpoint-interval", "0"],
                    os.path.join(tmp, "worker.out"), os.path.join(tmp, "worker.err"))

        def every_family_has_a_series():
            if server.poll() is not None:
                raise AssertionError(f"dem-server exited ({server.returncode}): {read(err)[-2000:]}")
            t, lab, ser = {}, {}, {}
            status, _, body = http_get(base + "/metrics", tokens["read"])
            if status != 200:
                raise AssertionError(f"/metrics: HTTP {status}: {body[:300]}")
            parse_exposition(body, t, lab, ser)
            for family, kind in t.items():
                types.setdefault(family, kind)
                labels.setdefault(family, set()).update(lab[family])
                series[family] = max(series.get(family, 0), ser[family])
            return all(series.get(f, 0) > 0 for f in types)

        if not poll_until(every_family_has_a_series, 120, interval=0.5):
            raise AssertionError("within 120 s of a worker starting a job, /metrics showed no series of " +
                                 ", ".join(f for f in sorted(types) if series.get(f, 0) == 0) +
                                 "; worker log:\n" + read(os.path.join(tmp, "worker.err"))[-2000:])
        missing_at_start = sorted(f for f, n in idle.items() if n == 0)
        print(f"grafana_dashboard: idle server: {len(idle)} families, without a series until a worker reports: "
              f"{missing_at_start or 'none'}")
        return types, labels, series
    finally:
        procs.stop_all()


# --------------------------------------------------------------------------------------------
# The files

PANEL_TYPES = {"stat", "timeseries", "bargauge", "gauge", "table", "barchart", "piechart", "state-timeline",
               "status-history", "heatmap", "text", "row"}
DATASOURCE_REF = {"type": "prometheus", "uid": "${datasource}"}


def walk_datasources(node, path, errors, allowed):
    """Every "datasource" anywhere in the dashboard is the variable (or Grafana's built-in one of the
    annotations)."""
    if isinstance(node, dict):
        for k, v in node.items():
            if k == "datasource" and v not in allowed:
                errors.append(f"{path}.datasource = {json.dumps(v)}: expected {json.dumps(DATASOURCE_REF)}")
            walk_datasources(v, f"{path}.{k}", errors, allowed)
    elif isinstance(node, list):
        for n, v in enumerate(node):
            walk_datasources(v, f"{path}[{n}]", errors, allowed)


def check_files(grafana_dir, errors):
    """Parses every file; returns [(where, expression text, Refs, legends)]."""
    with open(os.path.join(grafana_dir, "demservice-dashboard.json")) as f:
        dash = json.load(f)
    provider = yaml.safe_load(open(os.path.join(grafana_dir, "provisioning/dashboards/demservice.yaml")))
    sources = yaml.safe_load(open(os.path.join(grafana_dir, "provisioning/datasources/prometheus.yaml")))
    prometheus = yaml.safe_load(open(os.path.join(grafana_dir, "prometheus.yml")))

    # Dashboard provisioning: one file provider with a folder path.
    if provider.get("apiVersion") != 1 or not provider.get("providers"):
        errors.append("provisioning/dashboards/demservice.yaml: no apiVersion 1 with providers")
    for p in provider.get("providers") or []:
        if p.get("type") != "file" or not (p.get("options") or {}).get("path") or not p.get("name"):
            errors.append(f"provisioning/dashboards/demservice.yaml: provider {p.get('name')!r} needs a name, "
                          "type file and options.path")
    # Datasource provisioning: a Prometheus datasource with a uid.
    proms = [d for d in (sources.get("datasources") or []) if d.get("type") == "prometheus"]
    if sources.get("apiVersion") != 1 or len(proms) != 1 or not proms[0].get("uid") or not proms[0].get("url"):
        errors.append("provisioning/datasources/prometheus.yaml: expected apiVersion 1 and one prometheus datasource "
                      "with a uid and url")
    # The scrape configuration: /metrics with a bearer token from a file.
    jobs = [j for j in (prometheus.get("scrape_configs") or []) if j.get("job_name")]
    if not jobs:
        errors.append("prometheus.yml: no scrape_configs")
    for j in jobs:
        auth = j.get("authorization") or {}
        if j.get("metrics_path", "/metrics") != "/metrics" or auth.get("type") != "Bearer" or \
                not auth.get("credentials_file") or not (j.get("static_configs") or [{}])[0].get("targets"):
            errors.append(f"prometheus.yml: job {j['job_name']}: expected metrics_path /metrics, authorization "
                          "type Bearer with a credentials_file, and targets")

    # The dashboard.
    for key in ("uid", "title"):
        if not dash.get(key):
            errors.append(f"dashboard: no {key}")
    if not isinstance(dash.get("schemaVersion"), int) or dash["schemaVersion"] < 36:
        errors.append(f"dashboard: schemaVersion {dash.get('schemaVersion')!r} (expected >= 36)")
    variables = (dash.get("templating") or {}).get("list") or []
    names = [v.get("name") for v in variables]
    if len(set(names)) != len(names):
        errors.append(f"dashboard: duplicate variable names {names}")
    ds_vars = [v for v in variables if v.get("type") == "datasource"]
    if len(ds_vars) != 1 or ds_vars[0].get("name") != "datasource" or ds_vars[0].get("query") != "prometheus":
        errors.append("dashboard: expected one variable 'datasource' of type datasource with query prometheus, got " +
                      json.dumps(ds_vars))
    elif proms and (ds_vars[0].get("current") or {}).get("value") != proms[0].get("uid"):
        errors.append(f"dashboard: the datasource variable's default {ds_vars[0].get('current')} is not the "
                      f"provisioned datasource's uid {proms[0].get('uid')!r}")
    walk_datasources(dash, "dashboard", errors,
                     [DATASOURCE_REF, {"type": "grafana", "uid": "-- Grafana --"}])

    expressions = []
    for v in variables:
        if v.get("type") == "query":
            query = v.get("query")
            text = query.get("query") if isinstance(query, dict) else query
            if v.get("definition") not in (None, text):
                errors.append(f"variable {v['name']}: definition {v['definition']!r} is not its query {text!r}")
            refs = Refs()
            try:
                analyze_variable_query(text or "", refs)
            except PromQLError as e:
                errors.append(f"variable {v['name']}: {e}")
                continue
            expressions.append((f"variable {v['name']}", text, refs, []))
        elif v.get("type") not in ("datasource", "custom", "constant", "interval", "textbox"):
            errors.append(f"variable {v.get('name')}: type {v.get('type')!r} not checked by this test")

    panels = []
    for p in dash.get("panels") or []:
        panels.append(p)
        panels.extend(p.get("panels") or [])  # a collapsed row holds its panels
    data_panels = [p for p in panels if p.get("type") != "row"]
    if not data_panels:
        errors.append("dashboard: no panels")
    ids = [p.get("id") for p in panels]
    if len(set(ids)) != len(ids) or not all(isinstance(i, int) for i in ids):
        errors.append(f"dashboard: panel ids not unique integers: {ids}")
    for p in panels:
        where = f"panel {p.get('id')} {p.get('title')!r}"
        if p.get("type") not in PANEL_TYPES:
            errors.append(f"{where}: type {p.get('type')!r} not one of {sorted(PANEL_TYPES)}")
        g = p.get("gridPos") or {}
        if not all(isinstance(g.get(k), int) for k in "xywh") or g["x"] < 0 or g["w"] < 1 or g["h"] < 1 or \
                g["x"] + g["w"] > 24:
            errors.append(f"{where}: gridPos {g} (x + w <= 24, w and h >= 1)")
        if not p.get("title"):
            errors.append(f"{where}: no title")
        if p.get("type") == "row":
            continue
        targets = p.get("targets") or []
        if not targets:
            errors.append(f"{where}: no targets")
        if p.get("datasource") != DATASOURCE_REF:
            errors.append(f"{where}: datasource {p.get('datasource')} is not the variable")
        ref_ids = [t.get("refId") for t in targets]
        if len(set(ref_ids)) != len(ref_ids) or not all(ref_ids):
            errors.append(f"{where}: refIds {ref_ids} not unique")
        for t in targets:
            expr = t.get("expr")
            if not expr:
                errors.append(f"{where} target {t.get('refId')}: no expr")
                continue
            try:
                refs = analyze(expr)
            except PromQLError as e:
                errors.append(f"{where} target {t.get('refId')}: {expr!r}: {e}")
                continue
            if not refs.metrics:
                errors.append(f"{where} target {t.get('refId')}: {expr!r} queries no metric")
            legends = re.findall(r"\{\{\s*([^}\s]*)\s*\}\}", t.get("legendFormat") or "")
            expressions.append((f"{where} target {t.get('refId')}", expr, refs, legends))

    defined = set(names) | GRAFANA_BUILTINS
    for where, expr, refs, _ in expressions:
        for v in sorted(refs.variables - defined):
            errors.append(f"{where}: {expr!r} uses ${v}, not a variable of the dashboard")
    return expressions


def check_against_metrics(expressions, types, labels, series, errors):
    used = set()
    for where, expr, refs, legends in expressions:
        known_labels = set(TARGET_LABELS)
        for name in sorted(refs.metrics):
            family = family_of(name, types)
            if family is None:
                errors.append(f"{where}: {expr!r}: metric {name} is not exported by /metrics "
                              f"(it has: {', '.join(sorted(types))})")
                continue
            if where.startswith("panel"):  # the variables' metric is no chart of it
                used.add(family)
            if series.get(family, 0) == 0:
                errors.append(f"{where}: {name}: /metrics declared it but showed no series: its labels are unknown")
            known_labels |= labels.get(family, set())
        for metric, label in sorted(refs.matchers):
            family = family_of(metric, types)
            if family and label not in labels.get(family, set()) | TARGET_LABELS:
                errors.append(f"{where}: {expr!r}: {metric} has no label {label!r} "
                              f"(it has {sorted(labels.get(family, set()))} and the target's job, instance)")
        for label in sorted(refs.grouping | set(legends)):
            if label != "__auto" and label not in known_labels:
                errors.append(f"{where}: {expr!r}: label {label!r} is none of its metrics' labels {sorted(known_labels)}")
    for family in sorted(set(types) - used):
        errors.append(f"/metrics exports {family}, which no panel of the dashboard shows (give it a panel)")
    return used


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dem-server")
    ap.add_argument("--dem-worker")
    ap.add_argument("--demctl")
    ap.add_argument("--grafana-dir", required=True)
    ap.add_argument("--static-only", action="store_true",
                    help="check the files and their PromQL only, start no server (deploy/check.sh)")
    args = ap.parse_args()
    if not args.static_only and not (args.dem_server and args.dem_worker and args.demctl):
        ap.error("--dem-server, --dem-worker and --demctl are needed unless --static-only")

    # SIGTERM (a CTest timeout, Ctrl-C's cousin) unwinds: the processes are stopped, the scratch
    # directory removed. SIGKILL leaves the scratch directory; the processes die with this one.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    errors = []
    expressions = check_files(args.grafana_dir, errors)
    print(f"grafana_dashboard: {len(expressions)} expressions, metrics "
          f"{sorted(set().union(*(r.metrics for _, _, r, _ in expressions)))}")
    if not args.static_only:
        with tempfile.TemporaryDirectory(prefix="grafana-test-") as tmp:
            try:
                types, labels, series = scrape_server(args, tmp, errors)
            except (AssertionError, OSError, subprocess.SubprocessError) as e:
                print("grafana_dashboard: FAIL:", e)
                return 1
        print("grafana_dashboard: /metrics exports " +
              ", ".join(f"{f} ({types[f]}; {sorted(labels[f]) or 'no labels'})" for f in sorted(types)))
        check_against_metrics(expressions, types, labels, series, errors)
    for e in errors:
        print("grafana_dashboard: FAIL:", e)
    if errors:
        return 1
    print("grafana_dashboard: ok")
    return 0


if __name__ == "__main__":
    sys.exit(main())
