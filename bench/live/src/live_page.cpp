// The live view's page: one document (HTML, CSS, JS) whose plots are drawn by dygraphs, which
// this same server serves from Debian's libjs-dygraphs (/lib/dygraphs/...), so a browser on an
// offline bench network needs nothing from anywhere else. dygraphs rather than Chart.js (both are
// in Debian): it is made for long numeric time series redrawn often, and it zooms by dragging
// (double-click goes back) without a plugin, which the window's zoom needed. The page only reads
// (/api/status, /api/stream in its binary form) and can only stop (/api/stop with the token):
// there is no control on it that arms, changes gains or spins.

#include <string>

#include "axisbench/live/live_server.hpp"

namespace axisbench::bench {
namespace {

constexpr const char* kTokenMark = "__AXISBENCH_TOKEN__";

constexpr const char* kPage = R"PAGE(<!doctype html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>axisbench live</title>
<link rel="stylesheet" href="/lib/dygraphs/dygraph.min.css">
<script src="/lib/dygraphs/dygraph.min.js"></script>
<style>
body{font:13px system-ui,sans-serif;margin:0;background:#111;color:#ddd}
header{display:flex;gap:1em;align-items:center;padding:.5em 1em;background:#222;flex-wrap:wrap}
#state{font-weight:bold;font-size:18px;padding:.2em .6em;border-radius:4px;background:#333}
#stop{font-size:18px;font-weight:bold;background:#c00;color:#fff;border:0;border-radius:6px;
 padding:.4em 1.4em;cursor:pointer}
#stop.second{background:#700}
main{display:grid;grid-template-columns:1fr 300px;gap:.5em;padding:.5em}
.plot{width:100%;height:170px;background:#181818;margin-bottom:.4em}
.panel{background:#1b1b1b;padding:.5em;border-radius:4px;margin-bottom:.5em}
.bar{height:12px;background:#333;border-radius:3px;overflow:hidden;margin:2px 0 6px}
.bar div{height:100%;background:#3a3}
.bar div.amber{background:#e90}.bar div.red{background:#d22}
#timeline{display:flex;height:14px;margin-top:4px}
#timeline div{height:100%;border-right:1px solid #111}
table{border-collapse:collapse;width:100%}td{padding:1px 4px}td:last-child{text-align:right}
.legend{min-height:1.3em}.legend b{margin-right:.8em}
.dygraph-axis-label{color:#999}.dygraph-legend{background:transparent;position:static}
#zoomed{color:#fc3;display:none}
</style></head><body>
<header>
 <b>axisbench live</b><span id="state">connecting</span><span id="line"></span><span id="conn"></span>
 <button id="pause">pause</button>
 <label>window <select id="win"><option>5</option><option selected>10</option>
 <option>30</option><option>60</option></select> s</label>
 <button id="stop" title="first press: spool down; second press: zero at once">STOP</button>
 <span id="stopmsg"></span>
 <span id="zoomed">zoomed (drag: zoom further, shift-drag: pan, double-click: back)
  <button id="live">back to live</button></span>
</header>
<main><div id="plots"></div><div>
 <div class="panel"><b>timeline</b><div id="timeline"></div><div id="tltext"></div></div>
 <div class="panel"><b>monitors</b> (amber at half the limit, red at it)<div id="monitors"></div></div>
 <div class="panel"><b>rates and counters</b><table id="counters"></table></div>
 <div class="panel"><b>session</b><div id="session"></div></div>
</div></main>
<script>
"use strict";
const TOKEN = "__AXISBENCH_TOKEN__";
const PLOTS = [
 {title:"angle, rad", keys:[["target_rad","#fff"],["ref_angle_rad","#6cf"],["est_angle_rad","#fc3"],
   ["meas_angle_rad","#f6c"],["true_angle_rad","#6f6"]]},
 {title:"tracking error, rad", keys:[["err_est_rad","#fc3"],["err_meas_rad","#f6c"]]},
 {title:"torque, N m", keys:[["u_cmd_nm","#6cf"],["dist_est_nm","#f90"]]},
 {title:"loop lateness, us", keys:[["loop_late_us","#aaa"]]}];
const STATE_COLORS = {idle:"#555",checks:"#77a",calibrating:"#a7f",spool_up:"#aa3",
 closed_loop:"#3a3",spool_down:"#d80",disarmed:"#666",aborted:"#d22"};
let rows = [], paused = false, seenTruth = false, dropped = 0, ringDropped = 0, got = 0;
let over = false;  // the session has ended (the server said so, or closed the stream after it)
// zoomed: the operator dragged a zoom on a plot; every plot then shows that window and stops
// following the session until double-click or "back to live" (as pause does; rows still arrive).
let zoomed = false, fresh = false, lastDraw = 0;
// The state shown: from the newest row streamed, and from each status poll; when the server is
// gone (the session's process ended) the last one stays, marked as such, not replaced by an error.
function showState(state) {
  const st = document.getElementById("state");
  st.textContent = state; st.style.background = STATE_COLORS[state] || "#333";
}
const plots = document.getElementById("plots");
for (const p of PLOTS) {
  p.legend = document.createElement("div"); p.legend.className = "legend";
  p.legend.innerHTML = "<b>" + p.title + "</b><span></span>";
  p.div = document.createElement("div"); p.div.className = "plot";
  plots.appendChild(p.legend); plots.appendChild(p.div);
}
function windowS() { return Number(document.getElementById("win").value); }
function showZoomed(on) {
  zoomed = on; fresh = true;
  document.getElementById("zoomed").style.display = on ? "inline" : "none";
}
// A zoom on one plot (dygraphs calls this after a drag, and after the double-click that resets
// it) becomes every plot's time window; a reset on one resets them all.
let syncing = false;
function onZoom(graph, lo, hi) {
  if (syncing) return;
  syncing = true;
  showZoomed(graph.isZoomed());
  for (const p of PLOTS) {
    if (!p.graph || p.graph === graph) continue;
    if (zoomed) p.graph.updateOptions({dateWindow: [lo, hi]}); else p.graph.resetZoom();
  }
  syncing = false;
}
function backToLive() {
  syncing = true;
  for (const p of PLOTS) if (p.graph) p.graph.resetZoom();
  syncing = false;
  showZoomed(false);
}
function number(v) { return v === null || v === undefined || !isFinite(v) ? null : v; }
// At most ten redraws a second of what the window holds; none while paused or zoomed.
function draw(now) {
  if (!paused && !zoomed && fresh && rows.length && now - lastDraw >= 100) {
    lastDraw = now; fresh = false;
    const tEnd = rows[rows.length - 1].t_s, t0 = tEnd - windowS();
    let first = rows.length - 1;
    while (first > 0 && rows[first - 1].t_s >= t0) --first;
    const shown = rows.slice(first);
    for (const p of PLOTS) {
      const data = shown.map(r => [r.t_s].concat(p.keys.map(([k]) => number(r[k]))));
      const options = {file: data, dateWindow: [t0, tEnd],
        visibility: p.keys.map(([k]) => k !== "true_angle_rad" || seenTruth)};
      if (p.graph) { p.graph.updateOptions(options); continue; }
      p.graph = new Dygraph(p.div, data, Object.assign(options, {
        labels: ["t_s"].concat(p.keys.map(([k]) => k)), colors: p.keys.map(k => k[1]),
        labelsDiv: p.legend.querySelector("span"), legend: "always", labelsSeparateLines: false,
        connectSeparatedPoints: false, animatedZooms: false, axisLabelFontSize: 11,
        gridLineColor: "#333", axisLineColor: "#555", strokeWidth: 1.2,
        axes: {x: {valueFormatter: t => t.toFixed(3) + " s", axisLabelFormatter: t => t + " s"},
               y: {axisLabelWidth: 60}},
        zoomCallback: function(lo, hi) { onZoom(this, lo, hi); }}));
    }
  }
  requestAnimationFrame(draw);
}
requestAnimationFrame(draw);
document.getElementById("win").onchange = () => { fresh = true; };
document.getElementById("live").onclick = backToLive;
// The stream in its binary form (live_server.hpp): a text message saying the layout, then one
// binary message per batch. A row becomes an object with the JSON form's keys.
let layout = null, stream = null;  // stream: the WebSocket now open (the browser test closes it)
function decode(buffer) {
  const v = new DataView(buffer);
  if (!layout || String.fromCharCode(v.getUint8(0), v.getUint8(1), v.getUint8(2), v.getUint8(3)) !==
      "AXR1") throw new Error("the stream's binary message is not one this page knows");
  dropped = Number(v.getBigUint64(8, true)); ringDropped = Number(v.getBigUint64(16, true));
  const out = [], n = v.getUint32(4, true);
  for (let i = 0; i < n; ++i) {
    const at = layout.header_bytes + i * layout.row_bytes;
    const r = {step: Number(v.getBigUint64(at, true)), state: layout.states[v.getUint8(at + 8)],
               u_sat: (v.getUint8(at + 9) & 1) === 1};
    layout.fields.forEach((f, j) => { r[f] = number(v.getFloat64(at + 16 + 8 * j, true)); });
    out.push(r);
  }
  return out;
}
function connect() {
  const ws = stream = new WebSocket("ws://" + location.host + "/api/stream?rate=50&format=binary");
  ws.binaryType = "arraybuffer";
  ws.onmessage = ev => {
    if (typeof ev.data === "string") { layout = JSON.parse(ev.data); return; }
    const batch = decode(ev.data);
    // After a reconnect the server replays its last 10 s: those rows replace the ones held from
    // that step on (all of them when a new session's steps start again from 0), so the plots
    // never get a row twice or out of order.
    if (batch.length && rows.length && batch[0].step <= rows[rows.length - 1].step) {
      const from = batch[0].step;
      rows = rows.filter(r => r.step < from);
    }
    for (const r of batch) { if (r.true_angle_rad) seenTruth = true; rows.push(r); ++got; }
    if (batch.length) {
      fresh = true;
      const state = batch[batch.length - 1].state;
      showState(state); if (state === "disarmed" || state === "aborted") over = true;
    }
    const keep = rows.length ? rows[rows.length - 1].t_s - 60 : 0;
    let i = 0; while (i < rows.length && rows[i].t_s < keep) ++i;
    if (i) rows.splice(0, i);
  };
  ws.onclose = () => {
    layout = null;
    if (over) document.getElementById("conn").textContent = "session over; the server has closed";
    setTimeout(connect, 1000);
  };
}
connect();
document.getElementById("pause").onclick = ev => {
  paused = !paused; fresh = true; ev.target.textContent = paused ? "resume" : "pause";
};
let stopsSent = 0;
document.getElementById("stop").onclick = async () => {
  const msg = document.getElementById("stopmsg");
  try {
    const r = await fetch("/api/stop", {method: "POST", headers: {"X-Axisbench-Token": TOKEN}});
    msg.textContent = r.ok ? (++stopsSent === 1 ? "spooling down (press again: zero at once)"
                                                : "motors zeroed") : "refused: " + r.status;
    if (r.ok) document.getElementById("stop").className = "second";
  } catch (e) { msg.textContent = "no answer: " + e; }
};
function esc(s) { return String(s).replace(/[&<>]/g, c => ({"&":"&amp;","<":"&lt;",">":"&gt;"})[c]); }
async function poll() {
  try {
    const s = await (await fetch("/api/status")).json();
    showState(s.have_row ? s.state : "waiting for the session");
    if (s.session_over) over = true;
    document.getElementById("conn").textContent = over ? "session over" : "";
    document.getElementById("line").textContent = s.line;
    const tl = document.getElementById("timeline"), tEnd = s.t_s || 1;
    tl.innerHTML = s.timeline.map((e, i) => {
      const next = i + 1 < s.timeline.length ? s.timeline[i + 1].t_s : tEnd;
      const pct = Math.max(0.5, (next - e.t_s) / Math.max(tEnd - s.timeline[0].t_s, 1e-3) * 100);
      return '<div title="' + e.state + " from " + e.t_s.toFixed(2) + ' s" style="width:' + pct +
        "%;background:" + (STATE_COLORS[e.state] || "#444") + '"></div>';
    }).join("");
    document.getElementById("tltext").textContent =
      s.timeline.map(e => e.state + " " + e.t_s.toFixed(1) + "s").join(" > ");
    document.getElementById("monitors").innerHTML = s.monitors.map(m => {
      const f = Math.min(1, Math.abs(m.fraction));
      const cls = m.fraction >= 1 ? "red" : m.fraction >= 0.5 ? "amber" : "";
      return esc(m.name) + ": " + (m.value === null ? "-" : m.value.toPrecision(3)) + " / " +
        m.limit.toPrecision(3) + " " + m.unit + '<div class="bar"><div class="' + cls +
        '" style="width:' + (f * 100).toFixed(1) + '%"></div></div>';
    }).join("");
    const c = Object.assign({"IMU rate, Hz": s.imu_rate_hz.toFixed(0),
      "ESC rate (slowest), Hz": s.esc_rate_hz.toFixed(0), "rows here": got,
      "rows dropped for this page": dropped, "ring dropped": ringDropped,
      "stop requests": s.stops}, s.counters);
    for (const [k, v] of Object.entries(s.bus)) c["bus " + k] = v;
    document.getElementById("counters").innerHTML = Object.entries(c).map(([k, v]) =>
      "<tr><td>" + esc(k) + "</td><td>" + esc(v) + "</td></tr>").join("");
    let text = esc(s.session || "no session yet") + (s.session_over ? " (finished)" : "");
    if (s.tune) {
      const t = s.tune.current >= 0 ? s.tune.trials[s.tune.current] : null;
      text += "<br><b>tune</b>: " + (t ? "trial " + (s.tune.current + 1) + "/" + s.tune.trials.length +
        " '" + esc(t.name) + "'" : "hold on the last good gains");
      if (t) text += "<br>" + Object.entries(t.control).filter(([k]) =>
        k === "controller" || k.includes("gamma") || k.includes("gain")).map(([k, v]) =>
        esc(k) + " = " + esc(JSON.stringify(v))).join("<br>");
    }
    document.getElementById("session").innerHTML = text;
  } catch (e) {
    document.getElementById("conn").textContent =
      over ? "session over; the server has closed" : "no answer from the server";
  }
  setTimeout(poll, 500);
}
poll();
</script></body></html>
)PAGE";

}  // namespace

std::string live_page(const std::string& token) {
  std::string page(kPage);
  const auto at = page.find(kTokenMark);
  // The token is hex (random_token) or a test's; it goes into a JS string literal, so only
  // characters that need no escaping are let through.
  std::string safe;
  for (const char c : token)
    if ((c >= '0' && c <= '9') || (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z')) safe += c;
  if (at != std::string::npos) page.replace(at, std::string(kTokenMark).size(), safe);
  return page;
}

}  // namespace axisbench::bench
