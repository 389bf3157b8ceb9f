// The demservice dashboard: vanilla JS over dem-server's /api/ (no libraries, nothing from the
// network but this server). Views by hash: "" (jobs, sweeps, campaigns), #job/ID, #sweep/NAME,
// #campaign/ID. A token comes from the fragment (#token=T, optionally &job=ID | &sweep=NAME |
// &campaign=ID) or the form, is kept in sessionStorage (this tab only) and sent on every API call.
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

class ApiError extends Error {
  constructor(status, message) { super(message); this.status = status; }
}

async function api(path, method = "GET") {
  const headers = {};
  if (token()) headers["Authorization"] = "Bearer " + token();
  const res = await fetch(path, { method, headers, cache: "no-store" });
  let body = null;
  try { body = await res.json(); } catch (e) { body = null; }
  if (!res.ok) {
    const why = body && body.error ? body.error : "HTTP " + res.status;
    throw new ApiError(res.status, why);
  }
  return body;
}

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

function jobLabel(job) {
  const s = job.spec || {};
  const sample = s.sample || {};
  return "#" + job.id + " " + sample.spheresPerElement + "R, RD " + (100 * num(s.rd)).toFixed(0) + " %, σ3 " +
         (num(s.sigma3Pa) / 1e3).toFixed(0) + " kPa";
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
  if (name === "job" && id) stopView = jobView(view, id, alive);
  else if (name === "sweep" && id) stopView = sweepView(view, id, alive);
  else if (name === "campaign" && id) stopView = campaignView(view, id, alive);
  else stopView = homeView(view, alive);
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

function homeView(view, alive) {
  const jobsBox = el("div", { id: "jobs" });
  const sweepsBox = el("div", { id: "sweeps" });
  const campaignsBox = el("div", { id: "campaigns" });
  view.append(el("h2", { text: "Jobs" }), jobsBox, el("h2", { text: "Sweeps" }), sweepsBox,
              el("h2", { text: "Campaigns" }), campaignsBox);
  return every(LIST_REFRESH_MS, alive, async () => {
    const [jobs, sweeps, campaigns] = await Promise.all([newestJobs(), api("/api/sweeps"), api("/api/campaigns")]);
    if (!alive()) return;
    jobsBox.replaceChildren(jobsTable(jobs));
    sweepsBox.replaceChildren(sweepsTable(sweeps.sweeps || []));
    campaignsBox.replaceChildren(campaignsTable(campaigns.campaigns || []));
  });
}

/// The newest SHOWN_JOBS jobs. ListJobs pages by ascending id, so the listing is followed to its
/// end (MAX_PAGES pages of 1000 at most: beyond that the page shows the newest of those).
const SHOWN_JOBS = 500, MAX_PAGES = 20;
async function newestJobs() {
  let jobs = [], next = "";
  for (let i = 0; i < MAX_PAGES; ++i) {
    const r = await api("/api/jobs?page_size=1000" + (next ? "&page_token=" + encodeURIComponent(next) : ""));
    jobs = jobs.concat(r.jobs || []).slice(-SHOWN_JOBS);
    next = r.nextPageToken;
    if (!next) break;
  }
  return jobs;
}

function jobsTable(jobs) {
  if (!jobs.length) return el("p", { text: "No jobs yet (demctl submit ...)." });
  const t = el("table", { class: "jobs" });
  t.append(el("tr", {}, ...["id", "kind", "state", "sweep", "progress", "samples", "macro parameters"].map((h) => el("th", { text: h }))));
  for (const j of jobs.slice().reverse()) {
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

/// One job, live: the long poll appends samples to the four plots until the job has ended.
/// A button that POSTs `path` (a cancel): needs the submit role, and the token must own the job or
/// campaign (or be admin); the server's refusal is shown as any other error.
function cancelButton(path, what) {
  const b = el("button", { type: "button", class: "cancel", text: "Cancel " + what });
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
  const cancel = cancelButton(`/api/jobs/${encodeURIComponent(id)}/cancel`, "job " + id);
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
        (macroText(job.macro) ? " — " + macroText(job.macro) : "") + (job.error ? " — " + job.error : "") +
        (job.warnings || []).map((w) => " — warning: " + w).join("");
      progress.textContent = ended(job.state) ? "ended: " + state : progressText(job) || state;
      cancel.hidden = ended(job.state) || Boolean(job.cancelRequested);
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
    table.replaceChildren(el("h2", { text: "Jobs" }), jobsTable(jobs));
    return jobs.filter((j) => kindName((j.spec || {}).kind) === "triaxial").map((j) => ({ id: j.id, label: jobLabel(j) }));
  });
}

function campaignView(view, id, alive) {
  const title = el("h2", { text: "Campaign " + id });
  const meta = el("div", { class: "meta" });
  const cancel = cancelButton(`/api/campaigns/${encodeURIComponent(id)}/cancel`, "campaign " + id);
  view.append(title, meta, cancel);
  let experiment = "";
  return overlay(view, alive, ["q", "epsv"], async (table) => {
    const c = await api(`/api/campaigns/${encodeURIComponent(id)}`);
    experiment = (c.spec || {}).experiment || "";
    const state = stateName(c.state);
    title.textContent = "Campaign " + c.id + " — " + state + " (experiment " + experiment + ")";
    title.dataset.state = state;
    cancel.hidden = state !== "running";
    // The campaign's best; before one exists (or when the budget ran out first), the best so far
    // of the latest step that has one.
    const stepBests = (c.steps || []).map((s) => num(s.bestJobId)).filter((id) => id > 0);
    const best = num(c.bestJobId) || stepBests[stepBests.length - 1] || 0;
    meta.textContent = "best job " + (best || "–") + (num(c.bestJobId) ? "" : best ? " (best so far of its step)" : "") +
      "; target " + macroText(c.target) + (c.message ? " — " + c.message : "");
    const t = el("table", { class: "candidates" });
    t.append(el("tr", {}, ...["#", "round", "step", "model", "ang", "α", "Ec [MPa]", "φμ [°]", "job", "state", "macro"]
      .map((h) => el("th", { text: h }))));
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
        el("td", { text: macroText(k.macro) || k.error || "" })));
    }
    table.replaceChildren(el("h2", { text: "Candidates (best highlighted)" }), t);
    return (c.candidates || []).map((k) => ({
      id: k.jobId,
      label: (num(k.jobId) === best ? "best: " : "") + "#" + k.jobId + " " + (k.step || "").replace(/^CALIBRATION_STEP_/, "").toLowerCase(),
      cls: num(k.jobId) === best ? "curve best" : "curve dim",
    }));
  }, async (plots) => {
    if (!experiment) return;
    const e = await api(`/api/experiments/${encodeURIComponent(experiment)}`);
    const q = plots.q.add("experiment " + e.name, "#000", "experiment");
    const v = plots.epsv.add("experiment " + e.name, "#000", "experiment");
    for (const p of e.points || []) {
      q.points.push([100 * num(p.eps1), num(p.qPa) / 1e3]);
      v.points.push([100 * num(p.eps1), 100 * num(p.epsV)]);
    }
  });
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
