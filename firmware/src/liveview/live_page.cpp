#include "liveview/live_page.hpp"

namespace tagtruth::firmware {

// Everything the page needs is here: no external scripts, fonts or styles.
const char kLivePage[] = R"page(<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>tagtruth live</title>
<style>
body{font-family:sans-serif;margin:0;background:#1b1d21;color:#e6e6e6}
header{padding:6px 12px;background:#2a2d33;display:flex;gap:16px;align-items:center}
header h1{font-size:18px;margin:0}
#conn{font-size:13px;color:#f0a}
#conn.ok{color:#7d7}
main{display:flex;flex-wrap:wrap;gap:12px;padding:12px}
#view{flex:1 1 640px;max-width:960px}
#stream{width:100%;background:#000;min-height:240px;display:block}
#streammsg{font-size:13px;color:#fa6;min-height:1.2em}
#side{flex:0 0 330px}
table{border-collapse:collapse;width:100%;font-size:14px}
td,th{padding:2px 6px;border-bottom:1px solid #333;text-align:right;font-variant-numeric:tabular-nums}
th{text-align:left;color:#aaa;font-weight:normal}
.flag-bad{color:#f66}.flag-ok{color:#7d7}
#plots{flex:1 1 100%}
canvas{width:100%;height:140px;background:#111;display:block;margin-bottom:6px}
#controls{margin-top:10px;font-size:14px}
#controls button{margin:3px 2px;padding:4px 8px}
#controls input{width:150px}
#result{margin-top:6px;font-size:13px;min-height:1.2em;word-break:break-all}
#recording{font-size:13px;color:#fc6;margin-top:6px}
</style></head><body>
<header><h1>tagtruth live</h1><span id="conn">connecting...</span><span id="clock"></span></header>
<main>
<section id="view"><img id="stream" alt="camera stream"><div id="streammsg"></div></section>
<section id="side">
<table>
<tr><th></th><th>roll</th><th>pitch</th><th>yaw</th></tr>
<tr><th>attitude (&deg;)</th><td id="roll">-</td><td id="pitch">-</td><td id="yaw">-</td></tr>
<tr><th>measured (&deg;)</th><td id="mroll">-</td><td id="mpitch">-</td><td id="myaw">-</td></tr>
<tr><th>Euler rates (&deg;/s)</th><td id="droll">-</td><td id="dpitch">-</td><td id="dyaw">-</td></tr>
<tr><th>&sigma; (&deg;)</th><td id="sroll">-</td><td id="spitch">-</td><td id="syaw">-</td></tr>
<tr><th></th><th>p</th><th>q</th><th>r</th></tr>
<tr><th>body rates (&deg;/s)</th><td id="p">-</td><td id="q">-</td><td id="r">-</td></tr>
<tr><th>&sigma; rates (&deg;/s)</th><td id="sp">-</td><td id="sq">-</td><td id="sr">-</td></tr>
</table>
<table style="margin-top:8px">
<tr><th>tags used</th><td id="tags">-</td></tr>
<tr><th>detector</th><td id="tracking">-</td></tr>
<tr><th>tag size</th><td id="tagsize">-</td></tr>
<tr><th>outliers rejected</th><td id="outliers">-</td></tr>
<tr><th>loop frame rate (fps)</th><td id="fps">-</td></tr>
<tr><th>latency (ms)</th><td id="latency">-</td></tr>
<tr><th>dropped frames</th><td id="drops">-</td></tr>
<tr><th>reprojection (px)</th><td id="reproj">-</td></tr>
<tr><th>calibration</th><td id="calibrated">-</td></tr>
<tr><th>pivot</th><td id="pivot">-</td></tr>
<tr><th>filter</th><td id="initialised">-</td></tr>
<tr><th>frame</th><td id="seq">-</td></tr>
<tr><th>viewers</th><td id="viewers">-</td></tr>
</table>
<div id="controls">
<label>token <input id="token" type="password" autocomplete="off"></label><br>
<button id="photo">photo</button><button id="photo-overlay">photo + overlay</button><br>
<button id="video-start">start video</button><button id="video-stop">stop video</button><br>
<button id="raw-start">start raw recording</button><button id="raw-stop">stop raw</button>
<div id="result"></div><div id="recording"></div>
</div>
</section>
<section id="plots">
<canvas id="plot-roll"></canvas><canvas id="plot-pitch"></canvas><canvas id="plot-yaw"></canvas>
</section>
</main>
<script>
"use strict";
const $ = (id) => document.getElementById(id);
const WINDOW_S = 60;
let points = [];  // [t, roll, pitch, yaw, meas roll, pitch, yaw (or null), outlier]
let dirty = false;
const f = (v, d) => (v === null || v === undefined) ? "-" : Number(v).toFixed(d === undefined ? 2 : d);

function show(s) {
  const a = s.attitude, m = s.meas || [null, null, null];
  ["roll", "pitch", "yaw"].forEach((k, i) => {
    $(k).textContent = f(a[i]); $("m" + k).textContent = f(m[i]);
    $("d" + k).textContent = f(s.euler_rates[i]); $("s" + k).textContent = f(s.sigma[i], 3);
  });
  ["p", "q", "r"].forEach((k, i) => {
    $(k).textContent = f(s.body_rates[i]); $("s" + k).textContent = f(s.sigma_rates[i], 3);
  });
  $("tags").textContent = s.tags;
  $("tracking").textContent = s.tracking + " (" + s.tags_tracked + " tracked" +
      (s.full_search ? ", full-frame search at decimate " + s.decimate : "") + ")";
  $("tracking").className = s.tracking === "tracked" ? "flag-ok" : "flag-bad";
  $("tagsize").textContent = s.tag_size || "-";
  $("tagsize").className = s.tags_too_small ? "flag-bad" : "";
  $("outliers").textContent = s.outliers;
  $("fps").textContent = f(s.fps, 1);
  $("latency").textContent = f(s.latency_ms, 1);
  $("drops").textContent = s.drops;
  $("reproj").textContent = f(s.reproj_px, 2);
  $("calibrated").textContent = s.calibrated ? "inertial frame" : "camera frame (not calibrated)";
  $("calibrated").className = s.calibrated ? "flag-ok" : "flag-bad";
  // The air bearing's pivot: "moved" means the camera or the testbed moved.
  $("pivot").textContent = s.pivot === "moved" ? "MOVED: camera or testbed moved, learning again"
      : s.pivot === "locked" ? (s.pivot_prior ? "locked, prior in use" : "locked") : s.pivot;
  $("pivot").className = s.pivot === "moved" ? "flag-bad" : (s.pivot === "locked" ? "flag-ok" : "");
  $("initialised").textContent = s.initialised ? "running" : "initialising";
  $("seq").textContent = s.seq;
  $("viewers").textContent = s.viewers;
  $("clock").textContent = "t = " + f(s.t, 3) + " s";
  let rec = [];
  if (s.video.active) rec.push("video " + s.video.file + " (" + s.video.frames + " frames)");
  else if (s.video.error) rec.push("video stopped: " + s.video.error);
  if (s.raw.active) rec.push("raw " + s.raw.dir + " (" + s.raw.frames + " frames, " + s.raw.dropped + " dropped)");
  else if (s.raw.error) rec.push("raw stopped: " + s.raw.error);
  $("recording").textContent = rec.join(" | ");
}

function addPoint(s) {
  const m = s.meas || [null, null, null];
  const a = s.initialised ? s.attitude : [null, null, null];  // no estimate before the filter starts
  points.push([s.t, a[0], a[1], a[2], m[0], m[1], m[2], s.outlier ? 1 : 0]);
  const t0 = s.t - WINDOW_S;
  while (points.length && (points[0][0] < t0 || points[0][0] > s.t)) points.shift();
  dirty = true;
}

function drawAxis(id, k, name, colour) {
  const c = $(id), w = c.clientWidth, h = c.clientHeight;
  if (c.width !== w) c.width = w;
  if (c.height !== h) c.height = h;
  const g = c.getContext("2d");
  g.clearRect(0, 0, w, h);
  if (!points.length) return;
  const tEnd = points[points.length - 1][0], tStart = tEnd - WINDOW_S;
  let lo = Infinity, hi = -Infinity;
  for (const p of points) for (const v of [p[k], p[k + 3]]) if (v !== null) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
  if (hi - lo < 1) { const mid = (hi + lo) / 2; lo = mid - 0.5; hi = mid + 0.5; }
  const pad = (hi - lo) * 0.08; lo -= pad; hi += pad;
  const X = (t) => 40 + (t - tStart) / WINDOW_S * (w - 48), Y = (v) => 6 + (hi - v) / (hi - lo) * (h - 20);
  g.strokeStyle = "#333"; g.fillStyle = "#999"; g.font = "11px sans-serif";
  for (let i = 0; i <= 4; i++) {
    const v = lo + (hi - lo) * i / 4, y = Y(v);
    g.beginPath(); g.moveTo(40, y); g.lineTo(w - 8, y); g.stroke(); g.fillText((Math.abs(v) < 0.05 ? 0 : v).toFixed(1), 2, y + 4);
  }
  g.fillText(name + " (deg), last " + WINDOW_S + " s", 46, h - 3);
  for (const p of points) {
    if (p[k + 3] === null) continue;
    g.fillStyle = p[7] ? "#f44" : "#fa3";
    g.fillRect(X(p[0]) - 1.5, Y(p[k + 3]) - 1.5, 3, 3);
  }
  g.strokeStyle = colour; g.lineWidth = 1.5; g.beginPath();
  let prev = null;
  for (const p of points) {
    if (p[k] === null) { prev = null; continue; }
    // a yaw wrap (+180 -> -180) is not motion: lift the pen
    if (prev === null || Math.abs(p[k] - prev) > 180) g.moveTo(X(p[0]), Y(p[k])); else g.lineTo(X(p[0]), Y(p[k]));
    prev = p[k];
  }
  g.stroke();
}

function frame() {
  if (dirty) {
    dirty = false;
    drawAxis("plot-roll", 1, "roll", "#6af");
    drawAxis("plot-pitch", 2, "pitch", "#6d6");
    drawAxis("plot-yaw", 3, "yaw", "#c9f");
  }
  requestAnimationFrame(frame);
}

function connectEvents() {
  const es = new EventSource("/events");
  es.onopen = () => { $("conn").textContent = "connected"; $("conn").className = "ok"; };
  es.onerror = () => { $("conn").textContent = "disconnected, retrying"; $("conn").className = ""; };
  es.addEventListener("history", (e) => { points = JSON.parse(e.data); dirty = true; });
  es.onmessage = (e) => { const s = JSON.parse(e.data); show(s); addPoint(s); };
}

function startStream() {
  const img = $("stream");
  img.onerror = () => {
    $("streammsg").textContent = "stream unavailable (too many viewers?), retrying in 5 s";
    setTimeout(() => { img.src = "/stream.mjpg?" + Date.now(); }, 5000);
  };
  img.onload = () => { $("streammsg").textContent = ""; };
  img.src = "/stream.mjpg";
}

async function act(path) {
  const token = $("token").value;
  try { localStorage.setItem("tagtruth-token", token); } catch (e) {}
  $("result").textContent = "...";
  try {
    const r = await fetch(path, {method: "POST", headers: {"Authorization": "Bearer " + token}});
    const j = await r.json();
    $("result").textContent = (j.ok ? "saved: " : "error " + r.status + ": ") + j.message;
    $("result").className = j.ok ? "flag-ok" : "flag-bad";
  } catch (e) {
    $("result").textContent = "request failed: " + e; $("result").className = "flag-bad";
  }
}

window.addEventListener("load", () => {
  try { $("token").value = localStorage.getItem("tagtruth-token") || ""; } catch (e) {}
  $("photo").onclick = () => act("/api/photo?overlay=0");
  $("photo-overlay").onclick = () => act("/api/photo?overlay=1");
  $("video-start").onclick = () => act("/api/video/start");
  $("video-stop").onclick = () => act("/api/video/stop");
  $("raw-start").onclick = () => act("/api/raw/start");
  $("raw-stop").onclick = () => act("/api/raw/stop");
  connectEvents();
  startStream();  // after load: a never-ending multipart image must not hold the load event
  requestAnimationFrame(frame);
});
</script>
</body></html>
)page";

}  // namespace tagtruth::firmware
