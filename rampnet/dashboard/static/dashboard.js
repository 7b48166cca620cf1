// rampnet dashboard: reads /api/events (server-sent events) and draws the run. Read-only: the page
// sends nothing but GET requests. Text from the bus is set with textContent, never as HTML.
"use strict";

const SOURCE_COLOURS = {
  mpc: "#2e7d32", metaline: "#00838f", hero: "#6a1b9a", "hero-master": "#6a1b9a",
  "hero-slave": "#8e24aa", policy: "#1565c0", local: "#ef6c00", hold: "#c62828", dark: "#616161",
};
const run = { header: null, rows: new Map(), live: null };
let drawPending = false;

function el(tag, attrs, text) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) node.setAttribute(k, v);
  if (text !== undefined && text !== null) node.textContent = String(text);
  return node;
}
function fmt(x, digits) {
  return x === null || x === undefined ? "–" : Number(x).toFixed(digits === undefined ? 0 : digits);
}
function ms(s) { return s === null || s === undefined ? "–" : (1000 * s).toFixed(1) + " ms"; }
function badge(source) {
  const b = el("span", { class: "badge" }, source || "–");
  b.style.background = SOURCE_COLOURS[source] || "#9e9e9e";
  return b;
}
function sortedRows() { return [...run.rows.values()].sort((a, b) => a.k - b.k); }
function withState() { return sortedRows().filter((r) => r.occupancy_pct !== null); }

function occColour(occ) {
  // 0 % pale green, 15 % yellow, 30 %+ dark red
  const t = Math.max(0, Math.min(1, occ / 30));
  const hue = 120 * (1 - t);
  return `hsl(${hue}, 75%, ${75 - 35 * t}%)`;
}

function sparkline(values, colours, opts) {
  const w = 220, h = 28;
  const canvas = el("canvas", { width: w, height: h });
  const ctx = canvas.getContext("2d");
  const finite = values.filter((v) => v !== null && v !== undefined);
  const extra = opts && opts.line !== undefined && opts.line !== null ? [opts.line] : [];
  if (!finite.length) return canvas;
  const lo = Math.min(0, ...finite, ...extra), hi = Math.max(...finite, ...extra, lo + 1e-9);
  const x = (i) => (values.length < 2 ? w / 2 : (i * (w - 4)) / (values.length - 1) + 2);
  const y = (v) => h - 2 - ((v - lo) * (h - 4)) / (hi - lo);
  if (extra.length) {
    ctx.setLineDash([3, 3]); ctx.strokeStyle = "#a00"; ctx.beginPath();
    ctx.moveTo(0, y(extra[0])); ctx.lineTo(w, y(extra[0])); ctx.stroke(); ctx.setLineDash([]);
  }
  ctx.strokeStyle = "#888"; ctx.beginPath();
  let started = false;
  values.forEach((v, i) => {
    if (v === null || v === undefined) return;
    if (!started) { ctx.moveTo(x(i), y(v)); started = true; } else ctx.lineTo(x(i), y(v));
  });
  ctx.stroke();
  values.forEach((v, i) => {
    if (v === null || v === undefined) return;
    ctx.fillStyle = (colours && colours[i] && SOURCE_COLOURS[colours[i]]) || "#444";
    ctx.fillRect(x(i) - 1.5, y(v) - 1.5, 3, 3);
  });
  return canvas;
}

function drawHeader() {
  const h = run.header;
  if (!h) return;
  document.getElementById("scenario").textContent = h.scenario ? h.scenario : "(no layout yet)";
  document.getElementById("steps").textContent = h.steps ? ` of ${h.steps - 1}` : "";
}

function drawLive() {
  const live = run.live;
  if (!live) return;
  const f = live.figures;
  document.getElementById("step").textContent = f.last_k === null ? "–" : f.last_k;
  document.getElementById("latency").textContent =
    `${ms(f.latency_p50_s)} / ${ms(f.latency_p99_s)} over the last ${f.latency_steps} steps with a plan (${f.plans} plans)`;
  document.getElementById("share").textContent =
    f.share_on_plan === null ? "–" : (100 * f.share_on_plan).toFixed(1) + " %";
  const misses = Object.entries(f.misses).filter(([, n]) => n > 0);
  document.getElementById("misses").textContent =
    misses.length ? misses.map(([m, n]) => `${m}: ${n}`).join(", ") : "none";
  const c = live.coordinator;
  document.getElementById("coordinator").textContent =
    c ? `${c.planner}, ${c.phase} (step ${c.k})` : "no status seen";
  document.getElementById("model").textContent = c
    ? `${c.model_version < 0 ? "none" : "v" + c.model_version} · ${c.refits_accepted} accepted, ${c.refits_rejected} rejected${c.note ? " · " + c.note : ""}`
    : "–";
  document.getElementById("presence").textContent =
    Object.entries(live.presence).map(([role, ids]) => `${role} ${ids.length}`).join(", ") || "none";
  const bad = Object.entries(live.bad_messages);
  document.getElementById("bad").textContent =
    bad.length ? bad.map(([r, n]) => `${n} ${r}`).join(", ") : "0";
  const list = document.getElementById("alarms");
  list.replaceChildren();
  if (!live.alarms.length) list.append(el("li", { class: "none" }, "none"));
  for (const a of live.alarms) list.append(el("li", { "data-kind": a.kind, "data-subject": a.subject }, a.text));
  const last = withState().slice(-1)[0];
  document.getElementById("simtime").textContent =
    last && last.t_s !== null ? `${(last.t_s / 60).toFixed(1)} min` : "–";
}

function drawMeters(rows) {
  const h = run.header;
  const body = document.querySelector("#meters tbody");
  body.replaceChildren();
  if (!h) return;
  h.meters.forEach((meter, i) => {
    const answered = rows.filter((r) => r.source[i] !== null && r.source[i] !== undefined);
    const last = answered.slice(-1)[0];
    const lastState = rows.slice(-1)[0];
    const tr = el("tr", { "data-meter": meter });
    tr.append(el("td", {}, meter));
    const rate = last ? (last.applied_veh_h[i] !== null ? last.applied_veh_h[i] : last.rate_in_interval_veh_h && last.rate_in_interval_veh_h[i]) : null;
    tr.append(el("td", { class: "num rate" }, fmt(rate)));
    const src = el("td", { class: "source" });
    src.append(badge(last ? last.source[i] : null));
    tr.append(src);
    const q = lastState ? lastState.queue_veh[i] : null, w = lastState ? lastState.backlog_veh[i] : null;
    const storage = h.storage_veh ? h.storage_veh[i] : null;
    const cell = el("td", { class: "queue" });
    const scale = Math.max(storage || 0, (q || 0) + (w || 0), 1);
    const bar = el("span", { class: "bar" });
    const qs = el("span", { class: "queue" }); qs.style.width = `${(100 * (q || 0)) / scale}%`;
    const ws = el("span", { class: "waiting" });
    ws.style.left = `${(100 * (q || 0)) / scale}%`; ws.style.width = `${(100 * (w || 0)) / scale}%`;
    bar.append(qs, ws);
    if (storage) { const lim = el("span", { class: "limit" }); lim.style.left = `${Math.min(100, (100 * storage) / scale)}%`; bar.append(lim); }
    cell.append(bar, el("span", { class: "qtext" }, ` ${fmt(q)} + ${fmt(w)} waiting${storage ? " / " + fmt(storage) : ""}`));
    tr.append(cell);
    const hist = el("td");
    hist.append(sparkline(rows.map((r) => r.applied_veh_h[i]), rows.map((r) => r.source[i])));
    tr.append(hist);
    tr.append(el("td", { class: "note" }, last ? last.note[i] : ""));
    body.append(tr);
  });
  const legend = document.getElementById("legend");
  legend.replaceChildren();
  for (const s of Object.keys(SOURCE_COLOURS)) legend.append(badge(s));
}

function drawStations(rows) {
  const h = run.header;
  const body = document.querySelector("#stations tbody");
  body.replaceChildren();
  if (!h) return;
  const last = rows.slice(-1)[0];
  h.stations.forEach((station, i) => {
    const target = h.targets_pct ? h.targets_pct[i] : null;
    const tr = el("tr", { "data-station": station });
    tr.append(el("td", {}, station));
    const occ = last ? last.occupancy_pct[i] : null;
    const cell = el("td", { class: "num occupancy" }, `${fmt(occ, 1)} / ${fmt(target, 1)}`);
    if (occ !== null && target !== null && occ > target) cell.style.color = "#a00";
    tr.append(cell);
    tr.append(el("td", { class: "num flow" }, fmt(last ? last.flow_veh_h[i] : null)));
    const hist = el("td");
    hist.append(sparkline(rows.map((r) => r.occupancy_pct[i]), null, { line: target }));
    tr.append(hist);
    body.append(tr);
  });
}

function drawSpaceTime(rows) {
  const h = run.header;
  const box = document.getElementById("spacetime");
  box.replaceChildren();
  if (!h || !rows.length) return;
  const cell = Math.max(2, Math.min(14, Math.floor(900 / rows.length)));
  h.freeways.forEach((stations, f) => {
    const div = el("div", { class: "freeway" });
    div.append(el("div", { class: "label" }, `freeway ${f + 1}: ${stations.map((s) => h.stations[s]).join(" → ")}`));
    const rowH = Math.max(4, Math.min(16, Math.floor(240 / stations.length)));
    const canvas = el("canvas", { width: rows.length * cell, height: stations.length * rowH, "data-freeway": f });
    const ctx = canvas.getContext("2d");
    rows.forEach((r, t) => stations.forEach((s, y) => {
      ctx.fillStyle = occColour(r.occupancy_pct[s]);
      ctx.fillRect(t * cell, y * rowH, cell, rowH);
    }));
    div.append(canvas);
    box.append(div);
  });
  const legend = document.getElementById("occ-legend");
  legend.replaceChildren();
  for (const occ of [0, 10, 15, 20, 30]) {
    const b = el("span", { class: "badge" }, `${occ} %`);
    b.style.background = occColour(occ); b.style.color = "#222";
    legend.append(b);
  }
}

function draw() {
  drawPending = false;
  const rows = withState();
  drawHeader();
  drawLive();
  drawMeters(rows);
  drawStations(rows);
  drawSpaceTime(rows);
}

function schedule() {
  if (!drawPending) { drawPending = true; requestAnimationFrame(draw); }
}

function connect() {
  const source = new EventSource("/api/events");
  const status = document.getElementById("connection");
  source.addEventListener("open", () => { status.textContent = "live"; });
  source.addEventListener("error", () => { status.textContent = "reconnecting to the dashboard…"; });
  source.addEventListener("update", (event) => {
    const update = JSON.parse(event.data);
    if (update.header) run.header = update.header;
    for (const row of update.rows) run.rows.set(row.k, row);
    run.live = update;
    schedule();
    if (update.ended) {
      // the run is over and the dashboard stops a second later: stop listening, so the page
      // keeps the run's last state without a broken stream or refused reconnects
      source.close();
      status.textContent = "run ended";
    }
  });
}

document.addEventListener("DOMContentLoaded", connect);
