// Watches branches grow: the job list from GET /v1/jobs, and for the selected job its points
// (GET /v1/jobs/{id}/points?format=ndjson) then each new one from /v1/jobs/{id}/events.
// The event stream is read with fetch rather than EventSource, which cannot send the
// Authorization header a token-protected service needs (and a token in a URL ends up in logs).
"use strict";

const TOKEN_KEY = "lienm-token";
const TERMINAL = new Set(["succeeded", "failed", "cancelled"]);
const LIST_EVERY_MS = 5000;
const RETRY_MS = 2000;
const SVG_NS = "http://www.w3.org/2000/svg";

const $ = (id) => document.getElementById(id);
const view = { job: null, points: new Map(), stream: null, lastEventId: null, drawQueued: false };

// ---- the API ----

function token() {
  return sessionStorage.getItem(TOKEN_KEY) || "";
}

async function api(path, accept) {
  const headers = {};
  if (token()) headers.Authorization = "Bearer " + token();
  if (accept) headers.Accept = accept;
  const r = await fetch(path, { headers });
  if (r.status === 401) {
    askForToken(token() ? "The token was refused: type the service's token." : "This service needs a token.");
    throw new Error("unauthorised");
  }
  if (!r.ok) throw new Error(path + ": " + r.status + " " + (await problemDetail(r)));
  return r;
}

async function problemDetail(r) {
  try {
    const p = await r.json();
    return p.detail || p.title || "";
  } catch (_) {
    return "";
  }
}

function askForToken(why) {
  $("token-form").hidden = false;
  notice(why);
}

function notice(text) {
  $("notice").textContent = text || "";
  $("notice").hidden = !text;
}

// ---- the job list ----

async function loadJobs() {
  let list;
  try {
    list = await (await api("/v1/jobs?limit=100")).json();
  } catch (e) {
    if (e.message !== "unauthorised") notice("Could not list jobs: " + e.message);
    return;
  }
  if (!view.stream) notice("");
  renderJobs(list.jobs || []);
  if (!view.job && list.jobs && list.jobs.length) {
    const running = list.jobs.find((j) => j.state === "running");
    select((running || list.jobs[0]).id);
  }
}

function renderJobs(jobs) {
  const body = $("jobs").tBodies[0];
  body.replaceChildren(...jobs.map(jobRow));
  $("no-jobs").hidden = jobs.length > 0;
}

function jobRow(j) {
  const tr = document.createElement("tr");
  tr.dataset.id = j.id;
  if (view.job === j.id) tr.className = "selected";
  const p = j.progress || {};
  const points = p.max_points ? p.points + " / " + p.max_points : String(p.points ?? "");
  tr.append(cell(j.name || j.id), cell(j.state, "state " + j.state), cell(points, "num"), cell(shortTime(j.created_at)));
  if (p.max_points) tr.cells[2].append(meter(p.points / p.max_points));
  tr.addEventListener("click", () => select(j.id));
  return tr;
}

function cell(text, cls) {
  const td = document.createElement("td");
  td.textContent = text;
  if (cls) td.className = cls;
  return td;
}

function meter(fraction) {
  const m = document.createElement("meter");
  m.min = 0;
  m.max = 1;
  m.value = Math.min(Math.max(fraction || 0, 0), 1);
  return m;
}

// "2026-12-17T08:39:01.123Z" as "12-17 08:39" (UTC): the list has little room.
function shortTime(t) {
  const m = /^\d{4}-(\d\d-\d\d)T(\d\d:\d\d)/.exec(t || "");
  return m ? m[1] + " " + m[2] : String(t || "");
}

// ---- one job ----

async function select(id) {
  if (view.stream) view.stream.abort();
  Object.assign(view, { job: id, points: new Map(), stream: null, lastEventId: null });
  if (location.hash !== "#job=" + id) history.replaceState(null, "", "#job=" + id);
  for (const tr of $("jobs").tBodies[0].rows) tr.className = tr.dataset.id === id ? "selected" : "";
  $("job").hidden = false;
  $("job-name").textContent = id;
  showState("", null, null);
  setLinks(id);
  draw();
  try {
    const job = await (await api("/v1/jobs/" + id)).json();
    if (view.job !== id) return;
    showJob(job);
    await loadPoints(id);
    if (view.job === id && !TERMINAL.has(job.state)) follow(id);
  } catch (e) {
    if (e.message !== "unauthorised") notice("Could not load job " + id + ": " + e.message);
  }
}

async function loadPoints(id) {
  const text = await (await api("/v1/jobs/" + id + "/points?format=ndjson")).text();
  if (view.job !== id) return;
  for (const line of text.split("\n")) {
    if (!line.trim()) continue;
    const p = JSON.parse(line);
    view.points.set(p.seq, { seq: p.seq, f: p.frequency_hz, e: p.energy_j, stable: p.stable });
  }
  queueDraw();
}

function showJob(job) {
  $("job-name").textContent = job.name || job.id;
  $("job-id").textContent = job.id;
  showState(job.state, job.stop_reason, job.error);
  showProgress(job.progress || {}, TERMINAL.has(job.state));
}

function showState(state, stopReason, error) {
  const s = $("job-state");
  s.textContent = state;
  s.className = "state " + state;
  $("job-stop").textContent = error ? "error: " + error : stopReason ? "stopped: " + stopReason : "";
}

// `ended`: the job stopped, so the pace and the expected stop no longer apply.
function showProgress(p, ended) {
  const l = p.latest || {};
  const stop = ended ? null : p.expected_stop;
  const facts = [
    ["points", p.max_points ? p.points + " of " + p.max_points : p.points],
    ["latest point", l.seq ?? "none yet"],
    ["frequency", num(l.frequency_hz, 4, " Hz")],
    ["energy", exp(l.energy_j, " J")],
    ["probe amplitude", num(l.probe_amplitude, 3, " thicknesses")],
    ["points per minute", ended ? "–" : num(p.points_per_minute, 2)],
    ["expected stop", ended ? "ended" : stop ? stop.limit + " in ~" + stop.points_to_go + " points" + (stop.eta_s != null ? " (" + duration(stop.eta_s) + ")" : "") : "no estimate yet"],
  ];
  $("latest").replaceChildren(...facts.flatMap(([k, v]) => [el("dt", k), el("dd", v ?? "")]));
  $("limits").tBodies[0].replaceChildren(...(p.limits || []).map(limitRow));
}

function limitRow(l) {
  const tr = document.createElement("tr");
  const fmt = (v) => (l.limit === "max_points" ? String(v) : l.limit === "max_energy_j" ? exp(v, "") : num(v, 4));
  tr.append(cell(l.limit), cell(fmt(l.now), "num"), cell(fmt(l.value), "num"), cell(num(100 * l.fraction, 2, " %"), "num"));
  tr.cells[3].append(meter(l.fraction));
  return tr;
}

function el(tag, text) {
  const e = document.createElement(tag);
  e.textContent = String(text);
  return e;
}

// `digits` significant digits, never in exponent form (300, not 3e+2).
function num(v, digits, unit) {
  if (typeof v !== "number" || !isFinite(v)) return "–";
  const text = Math.abs(v) >= Math.pow(10, digits) ? v.toFixed(0) : v.toPrecision(digits);
  return text + (unit || "");
}

function exp(v, unit) {
  return typeof v === "number" && isFinite(v) ? v.toExponential(3) + (unit || "") : "–";
}

function duration(s) {
  if (!isFinite(s)) return "?";
  if (s < 90) return Math.round(s) + " s";
  if (s < 5400) return Math.round(s / 60) + " min";
  return (s / 3600).toFixed(1) + " h";
}

function setLinks(id) {
  const base = "/v1/jobs/" + id;
  for (const a of document.querySelectorAll("a[data-plot]")) link(a, base + "/plots/" + a.dataset.plot + ".svg", null);
  for (const a of document.querySelectorAll("a[data-export]")) link(a, base + "/points?format=" + a.dataset.export, id + "." + a.dataset.export);
  link(document.querySelector("a[data-spec]"), base + "/spec", id + ".spec.json");
}

function link(a, href, download) {
  a.href = href;
  a.target = "_blank";
  if (download) a.download = download;
  else a.removeAttribute("download");
}

// A plain link cannot carry the token: with one, fetch the file and hand over its bytes.
document.addEventListener("click", async (ev) => {
  const a = ev.target.closest && ev.target.closest("a[data-plot], a[data-export], a[data-spec]");
  if (!a || !token() || !a.href) return;
  ev.preventDefault();
  const tab = a.download ? null : window.open("", "_blank");
  try {
    const url = URL.createObjectURL(await (await api(a.getAttribute("href"))).blob());
    if (tab) tab.location = url;
    else Object.assign(document.createElement("a"), { href: url, download: a.download }).click();
  } catch (e) {
    if (tab) tab.close();
    if (e.message !== "unauthorised") notice(e.message);
  }
});

// ---- the event stream ----

async function follow(id) {
  const ctl = new AbortController();
  view.stream = ctl;
  $("live").hidden = false;
  let again = true;
  try {
    const headers = { Accept: "text/event-stream" };
    if (token()) headers.Authorization = "Bearer " + token();
    if (view.lastEventId) headers["Last-Event-ID"] = view.lastEventId;
    const r = await fetch("/v1/jobs/" + id + "/events", { headers, signal: ctl.signal });
    if (r.status === 401) {
      askForToken("This service needs a token.");
      again = false;
    } else if (!r.ok) {
      throw new Error("events: " + r.status);
    } else {
      notice("");
      again = await readEvents(r.body.getReader(), (ev) => onEvent(id, ev));
    }
  } catch (e) {
    if (ctl.signal.aborted) return;
    notice("The event stream broke (" + e.message + "); reconnecting.");
  }
  if (view.stream !== ctl) return;
  view.stream = null;
  $("live").hidden = true;
  if (again) setTimeout(() => view.job === id && !view.stream && follow(id), RETRY_MS);
}

// Reads server-sent events until the stream ends; true when it should be reopened (the
// job has not ended: the server stopped or the connection broke).
async function readEvents(reader, handle) {
  const decoder = new TextDecoder();
  let buf = "";
  let ended = false;
  for (;;) {
    const { value, done } = await reader.read();
    if (done) return !ended;
    buf += decoder.decode(value, { stream: true }).replace(/\r\n?/g, "\n");
    let cut;
    while ((cut = buf.indexOf("\n\n")) >= 0) {
      const ev = parseEvent(buf.slice(0, cut));
      buf = buf.slice(cut + 2);
      if (ev && handle(ev) === "ended") ended = true;
    }
  }
}

function parseEvent(block) {
  const ev = { event: "message", data: [], id: null };
  for (const line of block.split("\n")) {
    if (!line || line.startsWith(":")) continue;
    const i = line.indexOf(":");
    const field = i < 0 ? line : line.slice(0, i);
    const value = i < 0 ? "" : line.slice(i + 1).replace(/^ /, "");
    if (field === "event") ev.event = value;
    else if (field === "data") ev.data.push(value);
    else if (field === "id") ev.id = value;
  }
  return ev.data.length || ev.id ? { ...ev, data: ev.data.join("\n") } : null;
}

function onEvent(id, ev) {
  if (view.job !== id) return;
  if (ev.id) view.lastEventId = ev.id;
  let data = {};
  try {
    data = JSON.parse(ev.data);
  } catch (_) {
    return;
  }
  if (ev.event === "point") {
    onPoint(data);
  } else if (ev.event === "state") {
    showState(data.state, data.stop_reason, data.error);
    if (TERMINAL.has(data.state)) {
      refreshEnded(id);
      return "ended";
    }
  } else if (ev.event === "shutdown") {
    notice("The server is stopping; the page reconnects when it is back.");
  }
}

function onPoint(d) {
  // events stored by an older server carry no stability: keep what the export said
  const known = view.points.get(d.seq);
  const stable = typeof d.stable === "boolean" ? d.stable : known && known.stable;
  view.points.set(d.seq, { seq: d.seq, f: d.frequency_hz, e: d.energy_j, stable });
  if (d.progress) showProgress(d.progress);
  notice("");
  queueDraw();
}

// Once a job has ended: its final progress, and stability for the points seen live.
async function refreshEnded(id) {
  try {
    const job = await (await api("/v1/jobs/" + id)).json();
    if (view.job !== id) return;
    showJob(job);
    await loadPoints(id);
    loadJobs();
  } catch (_) {
    // the live view stays as it is
  }
}

// ---- the frequency-energy plot ----

const PLOT = { w: 760, h: 420, left: 70, right: 20, top: 16, bottom: 48 };

function queueDraw() {
  if (view.drawQueued) return;
  view.drawQueued = true;
  requestAnimationFrame(() => {
    view.drawQueued = false;
    draw();
  });
}

function draw() {
  const svg = $("fep");
  const pts = [...view.points.values()].filter((p) => p.e > 0 && isFinite(p.e) && isFinite(p.f)).sort((a, b) => a.seq - b.seq);
  svg.replaceChildren();
  if (!pts.length) {
    svg.append(svgText(PLOT.w / 2, PLOT.h / 2, view.job ? "no points yet" : "select a job", "empty"));
    return;
  }
  const x = logAxis(pts.map((p) => p.e), PLOT.left, PLOT.w - PLOT.right);
  const y = linearAxis(pts.map((p) => p.f), PLOT.h - PLOT.bottom, PLOT.top);
  drawFrame(svg, x, y);
  const line = pts.map((p, i) => (i ? "L" : "M") + x.at(p.e).toFixed(1) + " " + y.at(p.f).toFixed(1)).join("");
  svg.append(svgEl("path", { d: line, class: "branch" }));
  const r = pts.length > 400 ? 1.6 : 2.6;
  for (const p of pts) {
    const cls = p.stable === true ? "pt stable" : p.stable === false ? "pt unstable" : "pt live";
    svg.append(svgEl("circle", { cx: x.at(p.e).toFixed(1), cy: y.at(p.f).toFixed(1), r, class: cls }));
  }
  const last = pts[pts.length - 1];
  svg.append(svgEl("circle", { cx: x.at(last.e), cy: y.at(last.f), r: 4.5, class: "newest" }));
}

function drawFrame(svg, x, y) {
  const [x0, x1, y0, y1] = [PLOT.left, PLOT.w - PLOT.right, PLOT.h - PLOT.bottom, PLOT.top];
  for (const t of x.ticks) {
    svg.append(svgEl("line", { x1: x.at(t.v), x2: x.at(t.v), y1: y0, y2: y1, class: t.major ? "grid" : "grid minor" }));
    if (t.label) svg.append(svgText(x.at(t.v), y0 + 16, t.label, "tick"));
  }
  for (const t of y.ticks) {
    svg.append(svgEl("line", { x1: x0, x2: x1, y1: y.at(t.v), y2: y.at(t.v), class: "grid" }));
    svg.append(svgText(x0 - 6, y.at(t.v) + 4, t.label, "tick end"));
  }
  svg.append(svgEl("rect", { x: x0, y: y1, width: x1 - x0, height: y0 - y1, class: "frame" }));
  svg.append(svgText((x0 + x1) / 2, PLOT.h - 10, "energy (J)", "axis"));
  const yl = svgText(16, (y0 + y1) / 2, "frequency (Hz)", "axis");
  yl.setAttribute("transform", "rotate(-90 16 " + (y0 + y1) / 2 + ")");
  svg.append(yl);
}

// A log10 axis over `vs` from pixel `p0` to `p1`, ticked at decades (and 2, 5 when the span is
// short).
function logAxis(vs, p0, p1) {
  let lo = Math.log10(Math.min(...vs));
  let hi = Math.log10(Math.max(...vs));
  if (hi - lo < 0.3) [lo, hi] = [lo - 0.15, hi + 0.15];
  const pad = 0.03 * (hi - lo);
  [lo, hi] = [lo - pad, hi + pad];
  const at = (v) => p0 + ((Math.log10(v) - lo) / (hi - lo)) * (p1 - p0);
  const ticks = [];
  const few = hi - lo < 3;
  for (let k = Math.floor(lo); k <= Math.ceil(hi); k++) {
    for (const m of [1, 2, 3, 4, 5, 6, 7, 8, 9]) {
      const v = m * Math.pow(10, k);
      const l = Math.log10(v);
      if (l < lo || l > hi) continue;
      const labelled = m === 1 || (few && (m === 2 || m === 5));
      ticks.push({ v, major: m === 1, label: labelled ? (m === 1 ? "1e" + k : m + "e" + k) : null });
    }
  }
  return { at, ticks };
}

// A linear axis over `vs` with about six round ticks.
function linearAxis(vs, p0, p1) {
  let lo = Math.min(...vs);
  let hi = Math.max(...vs);
  if (hi - lo < 1e-9 * Math.max(1, Math.abs(hi))) [lo, hi] = [lo - 0.5, hi + 0.5];
  const pad = 0.05 * (hi - lo);
  [lo, hi] = [lo - pad, hi + pad];
  const raw = (hi - lo) / 6;
  const mag = Math.pow(10, Math.floor(Math.log10(raw)));
  const step = [1, 2, 2.5, 5, 10].map((m) => m * mag).find((s) => s >= raw);
  const at = (v) => p0 + ((v - lo) / (hi - lo)) * (p1 - p0);
  const digits = Math.max(0, -Math.floor(Math.log10(step) + 1e-9));
  const ticks = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi; v += step) ticks.push({ v, label: v.toFixed(digits) });
  return { at, ticks };
}

function svgEl(tag, attrs) {
  const e = document.createElementNS(SVG_NS, tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  return e;
}

function svgText(x, y, text, cls) {
  const t = svgEl("text", { x, y, class: cls });
  t.textContent = text;
  return t;
}

// ---- start ----

function jobFromHash() {
  const m = /job=([^&]+)/.exec(location.hash);
  return m ? decodeURIComponent(m[1]) : null;
}

$("token-form").addEventListener("submit", (ev) => {
  ev.preventDefault();
  sessionStorage.setItem(TOKEN_KEY, $("token").value);
  $("token").value = "";
  $("token-form").hidden = true;
  notice("");
  if (view.job) select(view.job);
  loadJobs();
});
$("refresh").addEventListener("click", loadJobs);
window.addEventListener("hashchange", () => {
  const id = jobFromHash();
  if (id && id !== view.job) select(id);
});

if (token()) $("token-form").hidden = true;
const first = jobFromHash();
if (first) select(first);
loadJobs();
setInterval(loadJobs, LIST_EVERY_MS);
