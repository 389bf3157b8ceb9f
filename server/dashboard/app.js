// The demservice dashboard: vanilla JS over dem-server's /api/ (no libraries, nothing from the
// network but this server). Views by hash: "" (jobs newest first, sweeps, campaigns, experiments),
// #job/ID, #sweep/NAME, #campaign/ID, and for a token with the submit role #submit (a job or a
// sweep, the fields of `demctl submit KIND` in its units) and #calibrate/EXPERIMENT (a campaign, the
// fields of `demctl calibrate`). A token comes from the fragment (#token=T, optionally &job=ID |
// &sweep=NAME | &campaign=ID) or the form, is kept in sessionStorage (this tab only) and sent in the
// Authorization header of every API call (never a cookie: another site's page cannot act with it).
// The buttons that act are shown only when /api/session says the token may (the server checks again).
"use strict";

const TOKEN_KEY = "demservice.token";
const LIST_REFRESH_MS = 3000;
const LONG_POLL_MS = 25000;
const OVERLAY_REFRESH_MS = 4000;
const COLORS = ["#0b6bcb", "#d1495b", "#2a9d8f", "#e9a03b", "#6a4c93", "#43aa8b", "#8c564b", "#f15bb5",
                "#577590", "#90be6d"];

// ---------------------------------------------------------------------------------------------
// Token and API

function token() { return sessionStorage.getItem(TOKEN_KEY) || ""; }

/// Takes a token (and a view) from the fragment, then rewrites the fragment to the view alone so the
/// token does not stay in the address bar or the history.
function takeTokenFromFragment() {
  const hash = location.hash.replace(/^#/, "");
  if (!hash.includes("=")) return;
  const params = new URLSearchParams(hash);
  if (params.has("token")) sessionStorage.setItem(TOKEN_KEY, params.get("token"));
  let route = "";
  for (const view of ["job", "sweep", "campaign"]) {
    if (params.has(view)) route = view + "/" + encodeURIComponent(params.get(view));
  }
  history.replaceState(null, "", location.pathname + location.search + (route ? "#" + route : ""));
}

/// A refusal of the API; a refusal of one field also has .field (its wire name), .value, .allowed.
class ApiError extends Error {
  constructor(status, message, body) {
    super(message);
    this.status = status;
    if (body && body.field) { this.field = body.field; this.value = body.value; this.allowed = body.allowed; }
  }
}

/// GET `path`, or POST it with `body` as JSON (the server takes POSTs as JSON only: its CSRF rule).
async function api(path, method = "GET", body = undefined) {
  const headers = {};
  if (token()) headers["Authorization"] = "Bearer " + token();
  const init = { method, headers, cache: "no-store" };
  if (method === "POST") {
    headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body === undefined ? {} : body);
  }
  const res = await fetch(path, init);
  let reply = null;
  try { reply = await res.json(); } catch (e) { reply = null; }
  if (!res.ok) {
    const why = reply && reply.error ? reply.error : "HTTP " + res.status;
    throw new ApiError(res.status, why, reply);
  }
  return reply;
}

/// What this token may do (GET /api/session), asked once per view; a token that may not even read
/// may do nothing.
let session = { may: {} };
async function loadSession() {
  try { session = await api("/api/session"); } catch (e) { session = { may: {}, error: e }; }
  return session;
}
const may = (action) => Boolean(session.may && session.may[action]);

function showError(err) {
  const box = document.getElementById("error");
  if (!err) { box.hidden = true; box.textContent = ""; return; }
  let text = err.message || String(err);
  if (err.status === 401) text += " — give a token in the form above (or open the page with #token=...)";
  if (err.status === 403) text += " — this token lacks the role, or the job is another token's";
  box.textContent = text;
  box.hidden = false;
}

// ---------------------------------------------------------------------------------------------
// Small helpers

const num = (v) => (v === undefined || v === null || v === "" ? 0 : Number(v));
const stateName = (s) => (s || "").replace(/^JOB_STATE_|^CAMPAIGN_STATE_/, "").toLowerCase();
const kindName = (k) => (k || "").replace(/^JOB_KIND_/, "").toLowerCase().replace("_", "-");
const ended = (s) => ["succeeded", "failed", "cancelled"].includes(stateName(s));

function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "class") e.className = v;
    else if (k === "text") e.textContent = v;
    else e.setAttribute(k, v);
  }
  for (const c of children) e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  return e;
}

function fixed(v, digits) { return Number.isFinite(v) ? v.toFixed(digits) : "–"; }

function progressText(job) {
  const p = job.progress || {};
  const parts = [];
  if (p.stage) parts.push(p.stage);
  if (p.phase) parts.push(p.phase);
  if (num(p.fraction) > 0) parts.push((100 * num(p.fraction)).toFixed(0) + " %");
  if (num(p.porosity) > 0) parts.push("n = " + num(p.porosity).toFixed(4));
  if (num(p.meanStressPa) > 0) parts.push("p = " + (num(p.meanStressPa) / 1e3).toFixed(1) + " kPa");
  if (num(p.unbalancedMax) > 0) parts.push("unbalanced " + num(p.unbalancedRatio).toPrecision(2) + " (stable < " + num(p.unbalancedMax) + ")");
  if (p.phase === "shear") parts.push("ε1 = " + (100 * num(p.eps1)).toFixed(2) + " %, q = " + (num(p.qPa) / 1e3).toFixed(1) + " kPa");
  if (num(p.step) > 0) parts.push("step " + num(p.step));
  return parts.join(" · ");
}

function macroText(m) {
  if (!m || !num(m.e0Pa)) return "";
  return "E0 " + (num(m.e0Pa) / 1e6).toFixed(1) + " MPa, ν0 " + num(m.nu0).toFixed(3) + ", φpeak " +
         num(m.phiPeakDeg).toFixed(1) + "°, φc " + num(m.phiCDeg).toFixed(1) + "°, ψ " + num(m.psiDeg).toFixed(1) + "°";
}

// A calibration step's parameter interval (the wire's ParameterInterval, demctl's interval_text):
// "ang = 0.912 ± 0.047 (95 %)", for E_c "E_c = 412 MPa ± 4.1 % (395..429 MPa, 95 %)", or why there
// is none ("no interval (1 replicate)").
const STEP_PARAMETER = {
  CALIBRATION_STEP_ANGULARITY: ["ang", "", 1], CALIBRATION_STEP_STIFFNESS_RATIO: ["α", "", 1],
  CALIBRATION_STEP_CONTACT_MODULUS: ["Ec", " MPa", 1e-6], CALIBRATION_STEP_FRICTION: ["φμ", "°", 1],
};
const sig = (v, digits) => (Number.isFinite(v) ? String(Number(v.toPrecision(digits))) : "–");
function intervalText(step, iv) {
  iv = iv || {};
  if (!iv.available) return iv.method || "–";
  const [name, unit, scale] = STEP_PARAMETER[step] || ["?", "", 1];
  const level = sig(100 * num(iv.confidence), 3) + " %";
  const est = num(iv.estimate), lo = num(iv.low), hi = num(iv.high);
  if (step === "CALIBRATION_STEP_CONTACT_MODULUS") {
    const rel = est > 0 ? (hi - lo) / 2 / est : 0;
    return name + " = " + sig(est * scale, 4) + unit + " ± " + sig(100 * rel, 2) + " % (" + sig(lo * scale, 4) + ".." +
      sig(hi * scale, 4) + unit + ", " + level + ")";
  }
  return name + " = " + sig(est, 4) + unit + " ± " + sig((hi - lo) / 2, 2) + unit + " (" + level + ")";
}
// A step's target/reached in its unit (E0 in MPa).
function stepValue(step, v) {
  if (step === "CALIBRATION_STEP_CONTACT_MODULUS") return sig(num(v) / 1e6, 4) + " MPa";
  if (step === "CALIBRATION_STEP_STIFFNESS_RATIO") return sig(num(v), 3);
  return sig(num(v), 4) + "°";
}

function jobLabel(job) {
  const s = job.spec || {};
  const sample = s.sample || {};
  return "#" + job.id + " " + sample.spheresPerElement + "R, RD " + (100 * num(s.rd)).toFixed(0) + " %" +
         (rdAtName(s.rdAt) === "sigma3" ? " at σ3" : "") + ", σ3 " + (num(s.sigma3Pa) / 1e3).toFixed(0) + " kPa";
}

/// Both RDs a finished sample or triaxial job reached: as prepared (at σ0) and after the compression
/// to σ3, and the preparations an --rd-at sigma3 job tried; "" before they are known.
function reachedRdText(job) {
  if (!num(job.rdPrepared) && !num(job.rdAtSigma3)) return "";
  const tried = (job.rdAttempts || []).length;
  return "RD reached " + fixed(100 * num(job.rdPrepared), 1) + " % as prepared (σ0), " +
         fixed(100 * num(job.rdAtSigma3), 1) + " % at σ3" + (tried ? " (" + tried + " preparations tried)" : "");
}

// ---------------------------------------------------------------------------------------------
// SVG plots: each a <div class="plot" data-plot=NAME data-points=N data-series=K> whose svg is
// redrawn from its series (a test watches data-points grow).

const SVG = "http://www.w3.org/2000/svg";
const W = 460, H = 300, M = { left: 58, right: 12, top: 24, bottom: 40 };

function svgEl(tag, attrs = {}, text) {
  const e = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (text !== undefined) e.textContent = text;
  return e;
}

/// About 5 round tick values over [lo, hi].
function ticks(lo, hi) {
  const span = hi - lo || 1;
  const raw = span / 5;
  const mag = Math.pow(10, Math.floor(Math.log10(raw)));
  const step = [1, 2, 2.5, 5, 10].map((f) => f * mag).find((s) => s >= raw) || raw;
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) out.push(Math.abs(v) < step * 1e-9 ? 0 : v);
  return out;
}

function range(values, includeZero) {
  let lo = Infinity, hi = -Infinity;
  for (const v of values) { if (Number.isFinite(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v); } }
  if (!Number.isFinite(lo)) { lo = 0; hi = 1; }
  if (includeZero) { lo = Math.min(lo, 0); hi = Math.max(hi, 0); }
  if (hi - lo < 1e-12) { hi = lo + (Math.abs(lo) > 0 ? Math.abs(lo) * 0.1 : 1); }
  const pad = (hi - lo) * 0.05;
  return [lo - (includeZero && lo === 0 ? 0 : pad), hi + pad];
}

class Plot {
  /// spec: {name, title, x: {label, of(sample)}, y: {label, of(sample)}, includeZero}
  constructor(spec) {
    this.spec = spec;
    this.series = [];  // {label, color, points: [[x, y]], cls}
    this.node = el("div", { class: "plot", "data-plot": spec.name, "data-points": "0", "data-series": "0" });
    this.draw();
  }
  add(label, color, cls = "curve") {
    const s = { label, color, cls, points: [] };
    this.series.push(s);
    return s;
  }
  draw() {
    const all = this.series.flatMap((s) => s.points);
    const [x0, x1] = range(all.map((p) => p[0]), true);
    const [y0, y1] = range(all.map((p) => p[1]), this.spec.includeZero !== false);
    const sx = (x) => M.left + ((x - x0) / (x1 - x0)) * (W - M.left - M.right);
    const sy = (y) => H - M.bottom - ((y - y0) / (y1 - y0)) * (H - M.top - M.bottom);
    const svg = svgEl("svg", { viewBox: `0 0 ${W} ${H}`, role: "img", "aria-label": this.spec.title });
    svg.append(svgEl("text", { x: M.left, y: 15, class: "title" }, this.spec.title));
    for (const t of ticks(x0, x1)) {
      svg.append(svgEl("line", { x1: sx(t), x2: sx(t), y1: M.top, y2: H - M.bottom, class: "grid" }));
      svg.append(svgEl("text", { x: sx(t), y: H - M.bottom + 14, "text-anchor": "middle" }, +t.toPrecision(6)));
    }
    for (const t of ticks(y0, y1)) {
      svg.append(svgEl("line", { x1: M.left, x2: W - M.right, y1: sy(t), y2: sy(t), class: "grid" }));
      svg.append(svgEl("text", { x: M.left - 5, y: sy(t) + 4, "text-anchor": "end" }, +t.toPrecision(6)));
    }
    svg.append(svgEl("line", { x1: M.left, x2: W - M.right, y1: H - M.bottom, y2: H - M.bottom, class: "axis" }));
    svg.append(svgEl("line", { x1: M.left, x2: M.left, y1: M.top, y2: H - M.bottom, class: "axis" }));
    svg.append(svgEl("text", { x: (M.left + W - M.right) / 2, y: H - 6, "text-anchor": "middle" }, this.spec.x.label));
    svg.append(svgEl("text", { x: 12, y: (M.top + H - M.bottom) / 2, "text-anchor": "middle",
                               transform: `rotate(-90 12 ${(M.top + H - M.bottom) / 2})` }, this.spec.y.label));
    for (const s of this.series) {
      if (!s.points.length) continue;
      const d = s.points.map((p, i) => (i ? "L" : "M") + sx(p[0]).toFixed(1) + " " + sy(p[1]).toFixed(1)).join("");
      const attrs = { d, class: s.cls };
      if (s.cls.startsWith("curve")) attrs.stroke = s.color;
      svg.append(svgEl("path", attrs));
      if (s.points.length === 1) {
        svg.append(svgEl("circle", { cx: sx(s.points[0][0]), cy: sy(s.points[0][1]), r: 2.5, fill: s.color }));
      }
    }
    this.node.replaceChildren(svg);
    this.node.dataset.points = String(all.length);
    this.node.dataset.series = String(this.series.filter((s) => s.points.length).length);
  }
}

// The four plots of a triaxial test: x is eps1 in %, y as named.
const PLOTS = [
  { name: "q", title: "q – ε1", y: { label: "q [kPa]", of: (s) => num(s.qPa) / 1e3 } },
  { name: "epsv", title: "εv – ε1 (dilation > 0)", y: { label: "εv [%]", of: (s) => 100 * num(s.epsV) } },
  { name: "porosity", title: "porosity – ε1", includeZero: false, y: { label: "n [%]", of: (s) => 100 * num(s.porosity) } },
  { name: "z", title: "coordination z – ε1", includeZero: false, y: { label: "z [-]", of: (s) => num(s.coordination) } },
];
const EPS1 = { label: "ε1 [%]", of: (s) => 100 * num(s.eps1) };

function makePlots(container, names = PLOTS.map((p) => p.name)) {
  const grid = el("div", { class: "plots" });
  container.append(grid);
  const plots = {};
  for (const p of PLOTS.filter((p) => names.includes(p.name))) {
    plots[p.name] = new Plot({ ...p, x: EPS1 });
    grid.append(plots[p.name].node);
  }
  return plots;
}

// ---------------------------------------------------------------------------------------------
// Views. Each returns a stop function; navigating away calls it (timers and polls end).

let stopView = () => {};
let generation = 0;  // a view's async loops stop when this moves on

function route() {
  stopView();
  showError(null);
  const gen = ++generation;
  const alive = () => gen === generation;
  const view = document.getElementById("view");
  view.replaceChildren();
  const [name, arg] = location.hash.replace(/^#/, "").split("/");
  const id = decodeURIComponent(arg || "");
  let stop = null, stopped = false;
  stopView = () => { stopped = true; if (stop) stop(); };
  loadSession().then(() => {
    if (!alive() || stopped) return;
    document.body.dataset.maySubmit = String(may("submitJob"));
    if (name === "job" && id) stop = jobView(view, id, alive);
    else if (name === "sweep" && id) stop = sweepView(view, id, alive);
    else if (name === "campaign" && id) stop = campaignView(view, id, alive);
    else if (name === "submit") stop = submitView(view, alive);
    else if (name === "calibrate" && id) stop = calibrateView(view, id, alive);
    else stop = homeView(view, alive);
  });
}

/// Runs `tick` now and every `ms` while the view is alive; errors are shown, not fatal.
function every(ms, alive, tick) {
  let timer = null;
  const run = async () => {
    if (!alive()) return;
    try { await tick(); showError(null); } catch (e) { if (alive()) showError(e); }
    if (alive()) timer = setTimeout(run, ms);
  };
  run();
  return () => clearTimeout(timer);
}

/// A notice shown once by the next start page ("submitted job 7").
let notice = "";

function homeView(view, alive) {
  const jobsBox = el("div", { id: "jobs" });
  const sweepsBox = el("div", { id: "sweeps" });
  const campaignsBox = el("div", { id: "campaigns" });
  const experimentsBox = el("div", { id: "experiments" });
  if (notice) { view.append(el("p", { class: "notice", id: "notice", text: notice })); notice = ""; }
  const jobsHead = el("h2", { text: "Jobs (newest first)" });
  if (may("submitJob")) jobsHead.append(" ", el("a", { href: "#submit", id: "submit-link", class: "action", text: "Submit a job or sweep" }));
  view.append(jobsHead, jobsBox, el("h2", { text: "Sweeps" }), sweepsBox,
              el("h2", { text: "Campaigns" }), campaignsBox, el("h2", { text: "Experiments" }), experimentsBox);
  return every(LIST_REFRESH_MS, alive, async () => {
    const [jobs, sweeps, campaigns, experiments] = await Promise.all([
      newestJobs(), api("/api/sweeps"), api("/api/campaigns"), api("/api/experiments")]);
    if (!alive()) return;
    jobsBox.replaceChildren(jobsTable(jobs));
    sweepsBox.replaceChildren(sweepsTable(sweeps.sweeps || []));
    campaignsBox.replaceChildren(campaignsTable(campaigns.campaigns || []));
    experimentsBox.replaceChildren(experimentsTable(experiments.experiments || []));
  });
}

/// The newest SHOWN_JOBS jobs, newest first: one page of ListJobs with newest_first.
const SHOWN_JOBS = 500;
async function newestJobs() {
  const r = await api("/api/jobs?newest_first=1&page_size=" + SHOWN_JOBS);
  return r.jobs || [];
}

/// Jobs in the order given (the start page's newest first).
function jobsTable(jobs) {
  if (!jobs.length) return el("p", { text: "No jobs yet (demctl submit ...)." });
  const t = el("table", { class: "jobs" });
  t.append(el("tr", {}, ...["id", "kind", "state", "sweep", "progress", "samples", "macro parameters"].map((h) => el("th", { text: h }))));
  for (const j of jobs) {
    const state = stateName(j.state);
    const sweep = j.sweep ? el("a", { href: "#sweep/" + encodeURIComponent(j.sweep), text: j.sweep }) : "";
    t.append(el("tr", { "data-job-id": j.id, "data-state": state },
      el("td", {}, el("a", { href: "#job/" + j.id, text: j.id })),
      el("td", { text: kindName((j.spec || {}).kind) }),
      el("td", { class: "state-" + state, text: state + (j.cancelRequested && !ended(j.state) ? " (cancelling)" : "") }),
      el("td", {}, sweep),
      el("td", { text: ended(j.state) ? (j.error || "") : progressText(j) }),
      el("td", { class: "num", text: num(j.sampleCount) }),
      el("td", { text: macroText(j.macro) })));
  }
  return t;
}

function sweepsTable(sweeps) {
  if (!sweeps.length) return el("p", { text: "No sweeps." });
  const t = el("table", { class: "sweeps" });
  t.append(el("tr", {}, el("th", { text: "sweep" }), el("th", { text: "jobs" }), el("th", { text: "created" })));
  for (const s of sweeps) {
    t.append(el("tr", { "data-sweep": s.name },
      el("td", {}, el("a", { href: "#sweep/" + encodeURIComponent(s.name), text: s.name })),
      el("td", { class: "num", text: s.jobs }),
      el("td", { text: new Date(num(s.createTimeMs)).toLocaleString() })));
  }
  return t;
}

function campaignsTable(campaigns) {
  if (!campaigns.length) return el("p", { text: "No campaigns." });
  const t = el("table", { class: "campaigns" });
  t.append(el("tr", {}, ...["id", "experiment", "state", "step", "rounds", "best job", "message"].map((h) => el("th", { text: h }))));
  for (const c of campaigns.slice().reverse()) {
    const state = stateName(c.state);
    t.append(el("tr", { "data-campaign-id": c.id, "data-state": state },
      el("td", {}, el("a", { href: "#campaign/" + c.id, text: c.id })),
      el("td", { text: (c.spec || {}).experiment || "" }),
      el("td", { class: "state-" + state, text: state }),
      el("td", { text: (c.step || "").replace(/^CALIBRATION_STEP_/, "").toLowerCase().replace("_", " ") }),
      el("td", { class: "num", text: c.rounds }),
      el("td", {}, num(c.bestJobId) ? el("a", { href: "#job/" + c.bestJobId, text: c.bestJobId }) : ""),
      el("td", { text: c.message || "" })));
  }
  return t;
}

function experimentsTable(experiments) {
  if (!experiments.length) return el("p", { text: "No experiments (demctl experiment import FILE ...)." });
  const t = el("table", { class: "experiments" });
  t.append(el("tr", {}, ...["experiment", "points", "RD [%]", "σ3 [kPa]", "macro parameters", ""].map((h) => el("th", { text: h }))));
  for (const e of experiments) {
    const start = may("startCampaign")
      ? el("a", { href: "#calibrate/" + encodeURIComponent(e.name), class: "action start-campaign", text: "Start a campaign" })
      : "";
    t.append(el("tr", { "data-experiment": e.name },
      el("td", { text: e.name }), el("td", { class: "num", text: (e.points || []).length }),
      el("td", { class: "num", text: fixed(100 * num(e.rd), 1) }),
      el("td", { class: "num", text: fixed(num(e.sigma3Pa) / 1e3, 1) }),
      el("td", { text: macroText(e.macro) }), el("td", {}, start)));
  }
  return t;
}

/// A button that POSTs `path` (a cancel): shown only when the token has the role (`action`, a key of
/// /api/session's "may"); the token must also own the job or campaign (or be admin), and the server's
/// refusal is shown as any other error.
function cancelButton(path, what, action) {
  const b = el("button", { type: "button", class: "cancel", text: "Cancel " + what });
  b.dataset.allowed = String(may(action));
  if (!may(action)) b.hidden = true;
  b.addEventListener("click", async () => {
    if (!confirm("Cancel " + what + "?")) return;
    b.disabled = true;
    try { await api(path, "POST"); showError(null); } catch (e) { showError(e); b.disabled = false; }
  });
  return b;
}

function jobView(view, id, alive) {
  const title = el("h2", { text: "Job " + id });
  const meta = el("div", { class: "meta" });
  const progress = el("div", { class: "progress", id: "progress", text: "…" });
  const cancel = cancelButton(`/api/jobs/${encodeURIComponent(id)}/cancel`, "job " + id, "cancelJob");
  view.append(title, meta, progress, cancel);
  const plots = makePlots(view);
  const series = {};
  for (const [name, plot] of Object.entries(plots)) series[name] = plot.add("job " + id, COLORS[0]);
  let after = 0;
  (async () => {
    for (;;) {
      if (!alive()) return;
      let r;
      try {
        r = await api(`/api/jobs/${encodeURIComponent(id)}/samples?after=${after}&wait_ms=${LONG_POLL_MS}`);
        showError(null);
      } catch (e) {
        if (!alive()) return;
        showError(e);
        if (e.status === 400 || e.status === 404) return;
        await new Promise((ok) => setTimeout(ok, 2000));
        continue;
      }
      if (!alive()) return;
      const job = r.job;
      const state = stateName(job.state);
      title.textContent = "Job " + job.id + " — " + kindName((job.spec || {}).kind) + ", " + state;
      title.dataset.state = state;
      meta.textContent = jobLabel(job) + (job.sweep ? ", sweep " + job.sweep : "") +
        (job.owner ? ", owner " + job.owner : "") +
        (job.worker ? ", worker " + job.worker : "") + ", " + num(job.sampleCount) + " samples" +
        (reachedRdText(job) ? " — " + reachedRdText(job) : "") +
        (macroText(job.macro) ? " — " + macroText(job.macro) : "") + (job.error ? " — " + job.error : "") +
        (job.warnings || []).map((w) => " — warning: " + w).join("");
      progress.textContent = ended(job.state) ? "ended: " + state : progressText(job) || state;
      cancel.hidden = !may("cancelJob") || ended(job.state) || Boolean(job.cancelRequested);
      if (r.samples.length) {
        for (const s of r.samples) {
          for (const p of PLOTS) series[p.name].points.push([EPS1.of(s), p.y.of(s)]);
        }
        for (const plot of Object.values(plots)) plot.draw();
        after = Number(r.lastSeq);
      }
      if (ended(job.state) && !r.more) return;
    }
  })();
  return () => {};
}

/// Fetches every sample of job `id` after `after` (several polls when there are many).
async function samplesOf(id, after) {
  let out = [];
  let job = null;
  for (;;) {
    const r = await api(`/api/jobs/${id}/samples?after=${after}&wait_ms=0`);
    job = r.job;
    out = out.concat(r.samples);
    after = Number(r.lastSeq);
    if (!r.more) return { job, samples: out, after };
  }
}

/// Curves of many jobs overlaid with a legend, refreshed while any runs. `jobsOf()` gives the jobs
/// (with .label, .cls); `extra(plots)` may add series (the experiment).
function overlay(view, alive, names, jobsOf, extra) {
  const legend = el("div", { class: "legend" });
  const table = el("div");
  view.append(legend);
  const plots = makePlots(view, names);
  view.append(table);
  const curves = {};  // job id -> {after, series by plot}
  let extraDone = false;
  return every(OVERLAY_REFRESH_MS, alive, async () => {
    const jobs = await jobsOf(table);
    if (!alive()) return;
    if (!extraDone && extra) { await extra(plots); extraDone = true; }
    let i = 0;
    for (const j of jobs) {
      const color = COLORS[i++ % COLORS.length];
      if (!curves[j.id]) {
        curves[j.id] = { after: 0, ended: false, series: {} };
        for (const [name, plot] of Object.entries(plots)) curves[j.id].series[name] = plot.add(j.label, color, j.cls || "curve");
      }
      const c = curves[j.id];
      for (const s of Object.values(c.series)) s.cls = j.cls || "curve";
      if (c.ended) continue;
      const r = await samplesOf(j.id, c.after);
      if (!alive()) return;
      for (const s of r.samples) {
        for (const p of PLOTS) if (c.series[p.name]) c.series[p.name].points.push([EPS1.of(s), p.y.of(s)]);
      }
      c.after = r.after;
      c.ended = ended(r.job.state);
    }
    for (const plot of Object.values(plots)) plot.draw();
    const first = Object.values(plots)[0];
    legend.replaceChildren(...first.series.filter((s) => s.points.length).map((s) =>
      el("span", {}, el("i", { style: s.cls === "experiment" ? "background:#000" : "background:" + s.color }), s.label)));
  });
}

function sweepView(view, name, alive) {
  view.append(el("h2", { text: "Sweep " + name }));
  return overlay(view, alive, ["q", "epsv", "porosity", "z"], async (table) => {
    let jobs = [], tokenParam = "";
    for (;;) {
      const r = await api(`/api/sweeps/${encodeURIComponent(name)}?page_size=1000${tokenParam}`);
      jobs = jobs.concat(r.jobs);
      if (!r.nextPageToken) break;
      tokenParam = "&page_token=" + encodeURIComponent(r.nextPageToken);
    }
    table.replaceChildren(el("h2", { text: "Jobs" }), jobsTable(jobs.slice().reverse()));
    return jobs.filter((j) => kindName((j.spec || {}).kind) === "triaxial").map((j) => ({ id: j.id, label: jobLabel(j) }));
  });
}

function campaignView(view, id, alive) {
  const title = el("h2", { text: "Campaign " + id });
  const meta = el("div", { class: "meta" });
  const cancel = cancelButton(`/api/campaigns/${encodeURIComponent(id)}/cancel`, "campaign " + id, "cancelCampaign");
  view.append(title, meta, cancel);
  // Every experiment of the campaign, spec.experiment first (several at once: issue 21 part 6).
  let experimentNames = [];
  return overlay(view, alive, ["q", "epsv"], async (table) => {
    const c = await api(`/api/campaigns/${encodeURIComponent(id)}`);
    experimentNames = [(c.spec || {}).experiment || "", ...((c.spec || {}).moreExperiments || [])].filter((n) => n);
    const several = experimentNames.length > 1;
    const state = stateName(c.state);
    title.textContent = "Campaign " + c.id + " — " + state + " (experiment" + (several ? "s " : " ") +
      experimentNames.join(", ") + ")";
    title.dataset.state = state;
    cancel.hidden = !may("cancelCampaign") || state !== "running";
    // The campaign's best; before one exists (or when the budget ran out first), the best so far
    // of the latest step that has one.
    const stepBests = (c.steps || []).map((s) => num(s.bestJobId)).filter((id) => id > 0);
    const best = num(c.bestJobId) || stepBests[stepBests.length - 1] || 0;
    meta.textContent = "best job " + (best || "–") + (num(c.bestJobId) ? "" : best ? " (best so far of its step)" : "") +
      "; target " + macroText(c.target) + (c.message ? " — " + c.message : "");
    // The steps: each one's status, target, the best candidate's mean (± the sd of its replicates)
    // and its parameter as value ± interval.
    const st = el("table", { class: "steps" });
    // Steps of more than one model (the closing check switched) or pass (the second pass; the step (d)
    // note says why): name each step's model, its pass ("3R pass 2 ang -> phi_c").
    const steps = c.steps || [];
    const modelOf = (s) => num((s.best || {}).spheresPerElement);
    const passOf = (s) => Math.max(1, num(s.passNumber));
    const switched = new Set(steps.map(modelOf).filter((m) => m > 0)).size > 1;
    const passes = steps.some((s) => passOf(s) > 1);
    // Several experiments: target and reached are the combined ones (mean; E0 geometric), and a column
    // gives each experiment's reached / target.
    st.append(el("tr", {}, ...["step", "status", "target", "reached", ...(several ? ["per experiment (reached / target)"] : []),
      "parameter (95 % interval)", "job", "note"].map((h) => el("th", { text: h }))));
    for (const s of steps) {
      const n = num(s.reachedReplicates);
      const reached = num(s.bestJobId)
        ? stepValue(s.step, s.reached) + (n >= 2 ? " ± " + stepValue(s.step, s.reachedSd) + " (sd of " + n + ")" : "")
        : "–";
      st.append(el("tr", { "data-step": s.step || "" },
        el("td", { text: (switched ? modelOf(s) + "R " : "") + (passes ? "pass " + passOf(s) + " " : "") +
          (s.step || "").replace(/^CALIBRATION_STEP_/, "").toLowerCase().replace("_", " ") }),
        el("td", { text: s.status || "" }), el("td", { class: "num", text: stepValue(s.step, s.target) }),
        el("td", { class: "num", text: reached }),
        ...(several ? [el("td", { class: "per-experiment", text: (s.experiments || []).map((x) => x.experiment + " " +
          (num(s.bestJobId) ? stepValue(s.step, x.reached) : "–") + " / " + stepValue(s.step, x.target)).join("; ") || "–" })] : []),
        el("td", { class: "interval", text: s.status === "running" && !(s.interval || {}).available ? "–" : intervalText(s.step, s.interval) }),
        el("td", {}, num(s.bestJobId) ? el("a", { href: "#job/" + s.bestJobId, text: s.bestJobId }) : "–"),
        el("td", { class: "note", text: s.note || "" })));
    }
    const replicates = Math.max(1, num(((c.spec || {}).settings || {}).replicates));
    const t = el("table", { class: "candidates" });
    t.append(el("tr", {}, ...["#", "round", "step", "model", "ang", "α", "Ec [MPa]", "φμ [°]", "job", "state",
      ...(replicates > 1 ? ["replicates"] : []), "macro" + (replicates > 1 ? " (mean ± sd)" : "") +
      (several ? " per experiment" : "")].map((h) => el("th", { text: h }))));
    // A candidate's macro parameters (mean ± sd), or at several experiments each one's.
    const macroOf = (k) => (macroText(k.macro) + (k.macroSd && replicates > 1 ? "; sd: " + macroText(k.macroSd) : "")) || k.error || "";
    const perExperiment = (k) => (k.experiments || []).map((x) => x.experiment + ": " +
      (k.earlyStop ? "stopped early" : macroText(x.macro) || stateName(x.jobState))).join(" | ");
    for (const k of c.candidates || []) {
      const p = k.params || {};
      t.append(el("tr", { class: num(k.jobId) === best ? "best" : "", "data-job-id": k.jobId },
        el("td", { text: k.index }), el("td", { text: k.round }),
        el("td", { text: (k.step || "").replace(/^CALIBRATION_STEP_/, "").toLowerCase().replace("_", " ") }),
        el("td", { text: p.spheresPerElement + "R" }), el("td", { class: "num", text: fixed(num(p.angularity), 3) }),
        el("td", { class: "num", text: fixed(num(p.stiffnessRatio), 3) }),
        el("td", { class: "num", text: fixed(num(p.contactModulusPa) / 1e6, 1) }),
        el("td", { class: "num", text: fixed(num(p.frictionDeg), 1) }),
        el("td", {}, el("a", { href: "#job/" + k.jobId, text: k.jobId })),
        el("td", { class: "state-" + stateName(k.jobState), text: stateName(k.jobState) }),
        ...(replicates > 1 ? [el("td", { class: "replicates",
          text: num(k.replicatesSucceeded) + "/" + (k.replicates || []).length + " (jobs " + (k.replicates || []).map((r) => r.jobId).join(", ") + ")" })] : []),
        several ? el("td", { class: "per-experiment", text: perExperiment(k) }) : el("td", { text: macroOf(k) })));
    }
    // Several experiments: each one's conditions and targets.
    const ex = el("table", { class: "campaign-experiments" });
    ex.append(el("tr", {}, ...["experiment", "σ3 [kPa]", "RD [%]", "final strain [%]", "targets"].map((h) => el("th", { text: h }))));
    for (const x of c.experiments || [])
      ex.append(el("tr", { "data-experiment": x.name || "" }, el("td", { text: x.name || "" }),
        el("td", { class: "num", text: fixed(num(x.sigma3Pa) / 1e3, 1) }), el("td", { class: "num", text: fixed(100 * num(x.rd), 1) }),
        el("td", { class: "num", text: fixed(100 * num(x.finalStrain), 2) }), el("td", { text: macroText(x.target) })));
    table.replaceChildren(...(several ? [el("h2", { text: "Experiments" }), ex] : []), el("h2", { text: "Steps" }), st,
      el("h2", { text: "Candidates (best highlighted)" }), t);
    return (c.candidates || []).map((k) => ({
      id: k.jobId,
      label: (num(k.jobId) === best ? "best: " : "") + "#" + k.jobId + " " + (k.step || "").replace(/^CALIBRATION_STEP_/, "").toLowerCase(),
      cls: num(k.jobId) === best ? "curve best" : "curve dim",
    }));
  }, async (plots) => {
    // Each experiment's curve (the candidates' curves are their jobs at the first experiment).
    for (const name of experimentNames) {
      const e = await api(`/api/experiments/${encodeURIComponent(name)}`);
      const q = plots.q.add("experiment " + e.name, "#000", "experiment");
      const v = plots.epsv.add("experiment " + e.name, "#000", "experiment");
      for (const p of e.points || []) {
        q.points.push([100 * num(p.eps1), num(p.qPa) / 1e3]);
        v.points.push([100 * num(p.eps1), 100 * num(p.epsV)]);
      }
    }
  });
}

// ---------------------------------------------------------------------------------------------
// Forms that act: a job or a sweep (#submit), a campaign (#calibrate/EXPERIMENT). Each input is
// bound to the wire field it sets (data-field, the name a refusal gives) and shows demctl's unit.

// flag: (demctl flag, wire field, scale from the flag's unit to SI, unit, kinds that have it; P
// porosity bounds, S sample, T triaxial), as client/python's JOB_KEYWORDS and client/job_flags.cpp:
// the one mapping of this client. null scale: converted specially (model, integers).
const JOB_FIELDS = [
  ["--model", "sample.spheres_per_element", null, "1R | 2R | 3R | 4R", "PST"],
  ["--ang", "sample.angularity", 1, "-", "PST"],
  ["--ec", "material.contact_modulus_pa", 1e6, "MPa", "PST"],
  ["--alpha", "material.stiffness_ratio", 1, "-", "PST"],
  ["--phi", "material.friction_deg", 1, "deg", "PST"],
  ["--density", "material.density_kg_per_m3", 1, "kg/m^3", "PST"],
  ["--damping", "material.local_damping", 1, "-", "PST"],
  ["--elements", "sample.elements", null, "count", "PST"],
  ["--rmax-rmin", "sample.rmax_over_rmin", 1, "-", "PST"],
  ["--sigma0", "refd.sigma0_pa", 1e3, "kPa", "PST"],
  ["--growth-rate", "refd.growth_rate", 1, "per step", "PST"],
  ["--growth-inertial-number", "refd.growth_inertial_number", 1, "-", "PST"],
  ["--preparation-damping", "refd.damping", 1, "-", "PST"],
  ["--frictionless-damping", "refd.frictionless_damping", 1, "-", "PST"],
  ["--fire-time-step", "refd.fire_time_step_factor", 1, "-", "PST"],
  ["--max-stiffness-ratio", "refd.max_stiffness_ratio", 1, "-", "PST"],
  ["--seed", "sample.seed", null, "integer", "PST"],
  ["--rd", "rd", 1e-2, "%", "ST", "required"],
  ["--rd-at", "rd_at", null, "prepared | sigma3: --rd of the prepared sample (at σ0) or after the compression to σ3", "ST"],
  ["--sigma3", "sigma3_pa", 1e3, "kPa", "ST", "required"],
  ["--n-min", "bounds.n_min", 1, "-", "ST", "optional"],
  ["--n-max", "bounds.n_max", 1, "-", "ST", "optional"],
  ["--final-strain", "triaxial.final_strain", 1e-2, "%", "T"],
  ["--inertial-number", "triaxial.inertial_number", 1, "-", "T"],
  ["--strain-rate", "triaxial.strain_rate_per_s", 1, "1/s", "T", "optional"],
  ["--sample-interval", "triaxial.sample_interval", 1e-2, "%", "T"],
  ["--initial-sample-interval", "triaxial.initial_sample_interval", 1e-2, "%", "T"],
  ["--cycles", "triaxial.cycles", 1e-2, "AT[:FRACTION],...: AT in %, FRACTION of q, default 0.5", "T", "optional"],
  ["--snapshots", "triaxial.snapshot_strains", 1e-2, "%, ascending: VTK snapshots", "T", "optional"],
  ["--packing", "packing", null, "file: x y z r clumpId per line; no --rd with it", "T", "optional"],
];
// The flags whose commas separate the items of ONE job's list (client/sweep_expand.cpp): parsed as
// demctl parses them, and in a sweep one value used by every job, never split into sweep values
// (inSweep: what a sweep allows, demctl sweep's words for a text with ';').
const ONE_JOB_LISTS = {
  "--cycles": { parse: parseCycles, placeholder: "e.g. 1:0.5,2",
    inSweep: "one cycle list AT[:FRACTION],... used by every job of the sweep (cycles cannot be swept; commas separate the cycles of one job)" },
  "--snapshots": { parse: parseSnapshots, placeholder: "e.g. 0,1,5,10,20",
    inSweep: "one strain list used by every job of the sweep (snapshots cannot be swept)" },
};
// demctl calibrate's own flags (client/python's CAMPAIGN_KEYWORDS), fields of the CampaignSpec.
const CAMPAIGN_FIELDS = [
  ["--budget", "settings.budget", null, "jobs"],
  ["--candidates", "settings.candidates_per_round", null, "per round"],
  ["--replicates", "settings.replicates", null, "per candidate (seeds SEED..SEED+R-1; each a job of the budget)"],
  ["--tol-phi-c", "settings.tolerance_phi_c_deg", 1, "deg"],
  ["--tol-nu0", "settings.tolerance_nu0", 1, "-"],
  ["--tol-e0", "settings.tolerance_e0", 1e-2, "%"],
  ["--tol-phi-peak", "settings.tolerance_phi_peak_deg", 1, "deg"],
  ["--tol-psi", "settings.tolerance_psi_deg", 1, "deg (after step d; outside it: next model 2R → 3R → 4R, all four again)"],
  ["--passes", "settings.max_passes", null, "per model (φc off its tolerance after step d: all four again; 1: one pass)"],
];
// The base job's flags a campaign takes (demctl calibrate has no --rd, --sigma3, bounds or packing:
// the experiment sets them; --final-strain 0: the experiment's last point).
const CAMPAIGN_JOB_FLAGS = ["--model", "--ang", "--ec", "--alpha", "--phi", "--elements", "--seed", "--sigma0",
  "--growth-rate", "--final-strain", "--inertial-number", "--sample-interval"];
const KINDS = { "triaxial": "T", "sample": "S", "porosity-bounds": "P" };
// --rd-at's names (client/job_flags.cpp, core's rd_at_name), in the order of the wire's enum RdAt.
const RD_AT = ["prepared", "sigma3"];
const rdAtName = (v) => (v === "RD_AT_SIGMA3" || v === 1 ? RD_AT[1] : RD_AT[0]);

const camel = (name) => name.replace(/_([a-z0-9])/g, (m, c) => c.toUpperCase());
function getPath(obj, path) {
  let o = obj;
  for (const part of path.split(".")) { if (o === undefined || o === null) return undefined; o = o[camel(part)]; }
  return o;
}
function setPath(obj, path, value) {
  const parts = path.split(".");
  let o = obj;
  for (const part of parts.slice(0, -1)) o = o[camel(part)] = o[camel(part)] || {};
  o[camel(parts[parts.length - 1])] = value;
}
/// SI -> the flag's unit, as demctl shows its defaults.
function shown(value, scale) {
  if (value === undefined || value === null || value === "") return "";
  return String(scale ? Number((Number(value) / scale).toPrecision(12)) : value);
}
/// The flag's unit -> SI, as demctl converts (a percentage divided by 100, kPa times 1000).
const toSI = (v, scale) => (scale < 1 ? v / Math.round(1 / scale) : v * scale);

class FormError extends Error {
  constructor(field, message) { super(message); this.field = field; }
}

/// A flag's refusal in demctl's words (client/job_flags.cpp bad_flag): "FLAG = VALUE: allowed ALLOWED".
const badFlag = (flag, value, allowed) => `${flag} = ${value === "" ? "''" : value}: allowed ${allowed}`;

/// A number as demctl reads one (the trimmed text whole, finite), or null.
function finiteNumber(text) {
  const t = text.trim();
  const v = Number(t);
  return t !== "" && Number.isFinite(v) ? v : null;
}

/// A comma list as demctl's parse_cycles and parse_snapshots split one (std::getline on ','): each
/// item through `item`, which throws its refusal; then a trailing comma (an empty last item that
/// getline does not return) refused with `trailing()`.
function commaList(text, item, trailing) {
  const items = text.split(",");
  if (text.endsWith(",")) items.pop();
  const values = items.map(item);
  if (text.endsWith(",")) throw trailing();
  return values;
}

/// --cycles "AT[:FRACTION],..." -> [{atStrain, unloadToFraction}] as demctl's parse_cycles: AT in %,
/// FRACTION of q (default 0.5). The syntax only: the values are the server's to check (core's).
function parseCycles(text, formText) {
  const allowed = "a list AT[:FRACTION],... of increasing axial strains 0 < AT < --final-strain = " +
    formText("--final-strain") + " (%), FRACTION of q in [0, 1) (default 0.5)";
  const refuse = () => new FormError("triaxial.cycles", badFlag("--cycles", text, allowed));
  return commaList(text, (item) => {
    const colon = item.indexOf(":");
    const at = finiteNumber(colon < 0 ? item : item.slice(0, colon));
    const fraction = finiteNumber(colon < 0 ? "0.5" : item.slice(colon + 1));
    if (at === null || fraction === null) throw refuse();
    return { atStrain: toSI(at, 1e-2), unloadToFraction: fraction };
  }, refuse);
}

/// --snapshots "0,1,5,10,20" -> the axial strains as fractions, as demctl's parse_snapshots. The
/// syntax only: ascending and the range are the server's to check.
function parseSnapshots(text, formText) {
  const allowed = "a list of ascending axial strains 0 <= eps1 <= --final-strain = " + formText("--final-strain") + " (%)";
  const refuse = (why) => new FormError("triaxial.snapshot_strains", badFlag("--snapshots", text, allowed + " (" + why + ")"));
  return commaList(text, (item) => {
    const v = finiteNumber(item);
    if (v === null) throw refuse(`"${item.trim()}" is not a number`);
    return toSI(v, 1e-2);
  }, () => refuse("an empty item at the end"));
}

/// One text: a number in the flag's unit -> the wire value (model "3R" -> 3; integers stay integers;
/// seeds as strings: int64 in JSON; a one-job list as its parser makes it). `formText(flag)` is
/// another input's text, for the ranges that name it.
function wireValue(row, text, formText = () => "") {
  const [flag, field, scale] = row;
  const t = text.trim();
  if (flag === "--model") {
    if (!/^[1-4]R$/i.test(t)) throw new FormError(field, badFlag(flag, t, "1R, 2R, 3R, 4R"));
    return Number(t[0]);
  }
  if (flag === "--rd-at") {  // the wire's enum by number (proto JSON takes either): 0 prepared, 1 sigma3
    const at = RD_AT.indexOf(t);
    if (at < 0) throw new FormError(field, badFlag(flag, t, RD_AT.join(", ")));
    return at;
  }
  if (flag === "--seed") {
    if (!/^\d{1,20}$/.test(t)) throw new FormError(field, badFlag(flag, t, "an integer 0..18446744073709551615"));
    return t;
  }
  if (ONE_JOB_LISTS[flag]) return ONE_JOB_LISTS[flag].parse(t, formText);
  const v = finiteNumber(t);
  if (v === null) throw new FormError(field, badFlag(flag, t, "a number"));
  if (scale === null) {
    if (!Number.isInteger(v)) throw new FormError(field, badFlag(flag, t, "an integer"));
    return v;
  }
  return toSI(v, scale);
}

/// The file chosen for --packing as the job carries it ({text, name}; demctl sends the file's text
/// and its path, the page the file's text and name), or null when none is.
async function chosenPacking(input) {
  const file = input.files && input.files[0];
  if (!file) return null;
  const text = await file.text();
  if (text === "") throw new FormError("packing", badFlag("--packing", file.name, "a packing file with spheres (it is empty)"));
  return { text, name: file.name };
}

/// A table of inputs for `rows`, filled from `defaults` (a message in the API's JSON) at `prefix`.
function fieldInputs(rows, defaults, prefix, lists) {
  const table = el("table", { class: "form" });
  const inputs = [];
  for (const row of rows) {
    const [flag, field, scale, unit, , note] = row;
    const wire = prefix + field;
    const attrs = { name: flag, "data-field": wire, "data-flag": flag };
    let input;
    if (flag === "--packing") {
      input = el("input", { type: "file", ...attrs });
    } else {
      input = el("input", { type: "text", ...attrs, size: lists ? 24 : 12 });
      const value = getPath(defaults, field);
      // The lists start empty: GetDefaults' job has none.
      if (ONE_JOB_LISTS[flag]) input.placeholder = ONE_JOB_LISTS[flag].placeholder;
      else if (flag === "--rd-at") input.value = rdAtName(value);
      else input.value = flag === "--model" ? (value ? value + "R" : "") : note ? (num(value) ? shown(value, scale) : "") : shown(value, scale);
    }
    const refusal = el("span", { class: "refusal", "data-for": wire });
    table.append(el("tr", {}, el("th", {}, el("label", { text: flag })), el("td", {}, input),
      el("td", { class: "unit", text: unit + (note ? " (" + note + ")" : "") }), el("td", {}, refusal)));
    inputs.push({ row, input, refusal, wire });
  }
  return { table, inputs };
}

/// Shows a refusal next to the input bound to its field (the server's wire name, or a form's check);
/// one no input is bound to goes to the form's own line.
function showRefusal(form, err) {
  for (const r of form.querySelectorAll(".refusal")) r.textContent = "";
  for (const i of form.querySelectorAll("input.refused")) i.classList.remove("refused");
  const general = form.querySelector(".form-error");
  general.textContent = "";
  if (!err) return;
  let field = err.field || "";
  if (field === "sample.angularity, sample.rmax_over_rmin") field = "sample.angularity";  // core's crossing rule
  if (field === "packing_name") field = "packing";  // --packing sets both
  field = field.replace(/^campaign\./, "");
  const inputs = [...form.querySelectorAll("input[data-field]")];
  const bound = (f) => inputs.find((i) => f === i.dataset.field || (f.startsWith(i.dataset.field) && "[. ".includes(f[i.dataset.field.length])));
  const input = field ? bound(field) || bound("base." + field) : null;
  const text = err.message + (err.status === 403 ? " — this token may not do that" : "");
  if (input) {
    input.classList.add("refused");
    form.querySelector(`.refusal[data-for="${input.dataset.field}"]`).textContent = text;
  } else {
    general.textContent = text;
  }
}

function notAllowed(view, what) {
  view.append(el("p", { class: "not-allowed", text: "This token may not " + what + " (it needs the submit role)." }));
  return () => {};
}

function submitView(view, alive) {
  view.append(el("h2", { text: "Submit a job or a sweep" }));
  if (!may("submitJob")) return notAllowed(view, "submit jobs");
  const form = el("form", { id: "submit-form", autocomplete: "off" });
  const kind = el("select", { name: "kind", id: "submit-kind" }, ...Object.keys(KINDS).map((k) => el("option", { value: k, text: k })));
  const asSweep = el("input", { type: "checkbox", id: "submit-sweep" });
  const sweepName = el("input", { type: "text", id: "sweep-name", placeholder: "default sweep-<UTC time>", "data-field": "sweep" });
  const fields = el("div");
  const check = el("button", { type: "button", id: "submit-check", text: "Check" });
  const send = el("button", { type: "submit", id: "submit-send", text: "Submit" });
  const result = el("p", { class: "result", id: "submit-result" });
  form.append(
    el("p", {}, el("label", {}, "kind ", kind), " ", el("label", {}, asSweep, " a sweep: every field may be a comma list, every combination is submitted"),
      " ", el("label", {}, "sweep name ", sweepName), el("span", { class: "refusal", "data-for": "sweep" })),
    el("p", { class: "hint", text: "The fields, units and defaults of `demctl submit KIND` (the defaults are the server's: GetDefaults). " +
      "--packing: a file the page reads and sends with the job (then no --rd). In a sweep --cycles and --snapshots are one list for every job." }),
    fields, el("p", {}, check, " ", send), el("p", { class: "form-error", role: "alert" }), result);
  view.append(form);
  let inputs = [], defaultJob = {};
  const load = async () => {
    const d = await api("/api/defaults?kind=" + kind.value);
    if (!alive()) return;
    defaultJob = d.job;
    const letter = KINDS[kind.value];
    const built = fieldInputs(JOB_FIELDS.filter((r) => r[4].includes(letter)), d.job, "", true);
    inputs = built.inputs;
    fields.replaceChildren(built.table);
    form.dataset.ready = kind.value;
  };
  kind.addEventListener("change", () => { form.dataset.ready = ""; load().catch(showError); });
  load().catch(showError);

  /// The request: {spec} for one job, {name, spec, lists} for a sweep (lists in SI, by wire field).
  const build = async () => {
    const letter = KINDS[kind.value];
    // The defaults' job (what `demctl submit KIND` starts from: every field the form has not too),
    // the form's fields over it.
    const spec = JSON.parse(JSON.stringify(defaultJob));
    spec.kind = "JOB_KIND_" + kind.value.toUpperCase().replace("-", "_");
    const lists = {};
    const given = {};
    const inputOf = (flag) => inputs.find((i) => i.row[0] === flag);
    const formText = (flag) => (inputOf(flag) ? inputOf(flag).input.value.trim() : "");
    const packing = inputOf("--packing") ? await chosenPacking(inputOf("--packing").input) : null;
    for (const { row, input } of inputs) {
      const [flag, field, , , , note] = row;
      if (flag === "--packing") continue;  // read above
      const text = input.value.trim();
      // demctl's rule: the packing is sheared as it is, so --rd is neither required nor allowed.
      if (flag === "--rd" && packing) {
        if (text !== "") throw new FormError(field, badFlag(flag, text, "no --rd with --packing (the packing is sheared as it is)"));
        continue;
      }
      if (text === "") {
        if (note === "required") throw new FormError(field, `${flag} is missing: allowed a value, required by submit ${kind.value}`);
        if (note === "optional") continue;
        throw new FormError(field, `${flag} = '': allowed a value (the default was ${input.defaultValue || "none"})`);
      }
      const oneList = ONE_JOB_LISTS[flag];
      if (asSweep.checked && oneList && text.includes(";")) throw new FormError(field, badFlag(flag, text, oneList.inSweep));
      const items = asSweep.checked && !oneList ? text.split(",") : [text];
      const values = items.map((t) => wireValue(row, t, formText));
      given[flag] = true;
      if (values.length > 1) lists[field] = values.map((v) => (typeof v === "string" ? Number(v) : v));
      else setPath(spec, field, values[0]);
    }
    if (letter !== "P" && Boolean(given["--n-min"]) !== Boolean(given["--n-max"])) {
      const [flag, field] = given["--n-min"] ? ["--n-min", "bounds.n_min"] : ["--n-max", "bounds.n_max"];
      throw new FormError(field, `${flag}: allowed only together with ${flag === "--n-min" ? "--n-max" : "--n-min"} (both or neither)`);
    }
    if (given["--n-min"]) spec.boundsGiven = true;
    if (packing) { spec.packing = packing.text; spec.packingName = packing.name; }
    if (asSweep.checked) return { path: "/api/sweeps", body: { name: sweepName.value.trim(), spec, lists } };
    return { path: "/api/jobs", body: { spec } };
  };
  const act = async (validateOnly) => {
    result.textContent = "";
    result.dataset.jobId = "";
    let request;
    try { request = await build(); } catch (e) { showRefusal(form, e); return; }
    showRefusal(form, null);
    check.disabled = send.disabled = true;
    try {
      if (validateOnly) {
        if (request.path === "/api/jobs") await api("/api/jobs", "POST", { ...request.body, validateOnly: true });
        else throw new FormError("", "a sweep is checked, every combination, when it is submitted");
        result.textContent = "The server accepts this job.";
        result.dataset.checked = "true";
        return;
      }
      const r = await api(request.path, "POST", request.body);
      if (!alive()) return;
      if (r.job) {
        notice = "Submitted job " + r.job.id + ".";
        result.dataset.jobId = r.job.id;
      } else {
        notice = "Submitted sweep " + r.sweep + ": jobs " + r.jobIds.join(", ") + ".";
        result.dataset.sweep = r.sweep;
      }
      location.hash = "#";
    } catch (e) {
      if (alive()) showRefusal(form, e);
    } finally {
      check.disabled = send.disabled = false;
    }
  };
  form.addEventListener("submit", (ev) => { ev.preventDefault(); act(false); });
  check.addEventListener("click", () => act(true));
  return () => {};
}

function calibrateView(view, experiment, alive) {
  view.append(el("h2", { text: "Start a calibration campaign on experiment " + experiment }));
  if (!may("startCampaign")) return notAllowed(view, "start campaigns");
  const form = el("form", { id: "campaign-form", autocomplete: "off", "data-experiment": experiment });
  const fields = el("div");
  const send = el("button", { type: "submit", id: "campaign-send", text: "Start the campaign" });
  form.append(el("p", { class: "hint", text: "The fields, units and defaults of `demctl calibrate --experiment " + experiment +
      "` (the server's: GetDefaults). RD and σ3 come from the experiment; --final-strain 0: its last point." }),
    fields, el("p", {}, send), el("p", { class: "form-error", role: "alert" }));
  view.append(form);
  let inputs = [];
  (async () => {
    const [d, e] = await Promise.all([api("/api/defaults?kind=triaxial"), api("/api/experiments/" + encodeURIComponent(experiment))]);
    if (!alive()) return;
    view.insertBefore(el("p", { class: "meta", text: "Experiment " + e.name + ": RD " + fixed(100 * num(e.rd), 1) + " %, σ3 " +
      fixed(num(e.sigma3Pa) / 1e3, 1) + " kPa, " + (e.points || []).length + " points; target " + macroText(e.macro) }), form);
    const settings = fieldInputs(CAMPAIGN_FIELDS, d.campaign, "", false);
    const base = fieldInputs(CAMPAIGN_JOB_FLAGS.map((f) => JOB_FIELDS.find((r) => r[0] === f)), d.campaign.base, "base.", false);
    inputs = settings.inputs.concat(base.inputs);
    fields.replaceChildren(el("h3", { text: "Search" }), settings.table, el("h3", { text: "Base job (starting values)" }), base.table);
    form.dataset.ready = "true";
    form.defaults = d.campaign;
  })().catch(showError);
  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const spec = { experiment, base: JSON.parse(JSON.stringify(form.defaults.base)), settings: JSON.parse(JSON.stringify(form.defaults.settings)) };
    try {
      for (const { row, input, wire } of inputs) {
        const v = wireValue(row, input.value);
        setPath(spec, wire, v);
      }
    } catch (e) { showRefusal(form, e); return; }
    showRefusal(form, null);
    send.disabled = true;
    try {
      const c = await api("/api/campaigns", "POST", { spec });
      if (!alive()) return;
      location.hash = "#campaign/" + c.id;
    } catch (e) {
      if (alive()) showRefusal(form, e);
    } finally {
      send.disabled = false;
    }
  });
  return () => {};
}

// ---------------------------------------------------------------------------------------------

document.getElementById("token-form").addEventListener("submit", (ev) => {
  ev.preventDefault();
  const input = document.getElementById("token-input");
  if (input.value) sessionStorage.setItem(TOKEN_KEY, input.value.trim());
  input.value = "";
  route();
});
document.getElementById("token-clear").addEventListener("click", () => {
  sessionStorage.removeItem(TOKEN_KEY);
  route();
});
window.addEventListener("hashchange", () => { takeTokenFromFragment(); route(); });
takeTokenFromFragment();
route();
