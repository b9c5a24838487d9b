// The live view's page: one self-contained document (HTML, CSS, JS; the plots are drawn on
// canvases by the script below), so a browser on an offline bench network needs nothing from
// anywhere but this server. The page only reads (/api/status, /api/stream) and can only stop
// (/api/stop with the token): there is no control on it that arms, changes gains or spins.

#include <string>

#include "axisbench/live/live_server.hpp"

namespace axisbench::bench {
namespace {

constexpr const char* kTokenMark = "__AXISBENCH_TOKEN__";

constexpr const char* kPage = R"PAGE(<!doctype html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>axisbench live</title>
<style>
body{font:13px system-ui,sans-serif;margin:0;background:#111;color:#ddd}
header{display:flex;gap:1em;align-items:center;padding:.5em 1em;background:#222;flex-wrap:wrap}
#state{font-weight:bold;font-size:18px;padding:.2em .6em;border-radius:4px;background:#333}
#stop{font-size:18px;font-weight:bold;background:#c00;color:#fff;border:0;border-radius:6px;
 padding:.4em 1.4em;cursor:pointer}
#stop.second{background:#700}
main{display:grid;grid-template-columns:1fr 300px;gap:.5em;padding:.5em}
canvas{width:100%;height:170px;background:#181818;display:block;margin-bottom:.4em}
.panel{background:#1b1b1b;padding:.5em;border-radius:4px;margin-bottom:.5em}
.bar{height:12px;background:#333;border-radius:3px;overflow:hidden;margin:2px 0 6px}
.bar div{height:100%;background:#3a3}
.bar div.amber{background:#e90}.bar div.red{background:#d22}
#timeline{display:flex;height:14px;margin-top:4px}
#timeline div{height:100%;border-right:1px solid #111}
table{border-collapse:collapse;width:100%}td{padding:1px 4px}td:last-child{text-align:right}
.legend span{margin-right:.8em}
</style></head><body>
<header>
 <b>axisbench live</b><span id="state">connecting</span><span id="line"></span><span id="conn"></span>
 <button id="pause">pause</button>
 <label>window <select id="win"><option>5</option><option selected>10</option>
 <option>30</option><option>60</option></select> s</label>
 <button id="stop" title="first press: spool down; second press: zero at once">STOP</button>
 <span id="stopmsg"></span>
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
// The state shown: from the newest row streamed, and from each status poll; when the server is
// gone (the session's process ended) the last one stays, marked as such, not replaced by an error.
function showState(state) {
  const st = document.getElementById("state");
  st.textContent = state; st.style.background = STATE_COLORS[state] || "#333";
}
const plots = document.getElementById("plots");
for (const p of PLOTS) {
  const c = document.createElement("canvas"); p.canvas = c;
  const legend = document.createElement("div"); legend.className = "legend";
  legend.innerHTML = "<b>" + p.title + "</b> " + p.keys.map(k =>
    '<span style="color:' + k[1] + '">' + k[0] + "</span>").join("");
  plots.appendChild(legend); plots.appendChild(c);
}
function windowS() { return Number(document.getElementById("win").value); }
function draw() {
  if (!paused && rows.length) {
    const tEnd = rows[rows.length - 1].t_s, t0 = tEnd - windowS();
    for (const p of PLOTS) {
      const c = p.canvas, w = c.width = c.clientWidth, h = c.height = c.clientHeight;
      const g = c.getContext("2d");
      const shown = rows.filter(r => r.t_s >= t0);
      let lo = Infinity, hi = -Infinity;
      for (const r of shown) for (const [k] of p.keys) {
        if (k === "true_angle_rad" && !seenTruth) continue;
        const v = r[k]; if (v === null || v === undefined) continue;
        lo = Math.min(lo, v); hi = Math.max(hi, v);
      }
      if (!isFinite(lo)) continue;
      if (hi - lo < 1e-9) { hi += 1e-3; lo -= 1e-3; }
      const pad = (hi - lo) * 0.08; lo -= pad; hi += pad;
      const x = t => (t - t0) / windowS() * w, y = v => h - (v - lo) / (hi - lo) * h;
      g.strokeStyle = "#333"; g.fillStyle = "#888"; g.font = "11px sans-serif";
      for (let i = 1; i <= 4; ++i) {  // not at the bottom: the time labels are there
        const v = lo + (hi - lo) * i / 4; g.beginPath(); g.moveTo(0, y(v)); g.lineTo(w, y(v));
        g.stroke(); g.fillText(v.toPrecision(3), 2, y(v) - 2);
      }
      g.fillText(t0.toFixed(1) + " s", 2, h - 2); g.fillText(tEnd.toFixed(1) + " s", w - 50, h - 2);
      for (const [k, color] of p.keys) {
        if (k === "true_angle_rad" && !seenTruth) continue;
        g.strokeStyle = color; g.beginPath(); let started = false;
        for (const r of shown) {
          const v = r[k]; if (v === null || v === undefined) { started = false; continue; }
          if (!started) { g.moveTo(x(r.t_s), y(v)); started = true; } else g.lineTo(x(r.t_s), y(v));
        }
        g.stroke();
      }
    }
  }
  requestAnimationFrame(draw);
}
requestAnimationFrame(draw);
function connect() {
  const ws = new WebSocket("ws://" + location.host + "/api/stream?rate=50");
  ws.onmessage = ev => {
    const m = JSON.parse(ev.data); dropped = m.dropped; ringDropped = m.ring_dropped;
    for (const r of m.rows) { if (r.true_angle_rad) seenTruth = true; rows.push(r); ++got; }
    if (m.rows.length) {
      const state = m.rows[m.rows.length - 1].state;
      showState(state); if (state === "disarmed" || state === "aborted") over = true;
    }
    const keep = rows.length ? rows[rows.length - 1].t_s - 60 : 0;
    let i = 0; while (i < rows.length && rows[i].t_s < keep) ++i;
    if (i) rows.splice(0, i);
  };
  ws.onclose = () => {
    if (over) document.getElementById("conn").textContent = "session over; the server has closed";
    setTimeout(connect, 1000);
  };
}
connect();
document.getElementById("pause").onclick = ev => {
  paused = !paused; ev.target.textContent = paused ? "resume" : "pause";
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
