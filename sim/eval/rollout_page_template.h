// The rollout viewer page (rollout_html.cpp fills in __CVGNN_TITLE__ and __CVGNN_DATA__). Not a
// public header: it is the page's source, kept apart from the C++ that writes it.
#pragma once

namespace cvgnn::sim::detail {

inline constexpr const char* kRolloutPageTemplate = R"cvgnnpage(<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>__CVGNN_TITLE__</title>
<script>
// Script errors and console.error, kept for #viewer-errors (headless tests read them).
window.cvgnnErrors = [];
function cvgnnReport(message) {
  window.cvgnnErrors.push(String(message));
  var el = document.getElementById("viewer-errors");
  if (el) { el.textContent = window.cvgnnErrors.join("\n"); el.style.display = "block"; }
}
window.addEventListener("error", function (e) {
  cvgnnReport("error: " + e.message + " (line " + e.lineno + ")");
});
window.addEventListener("unhandledrejection", function (e) {
  cvgnnReport("unhandled rejection: " + e.reason);
});
(function () {
  var original = console.error;
  console.error = function () {
    cvgnnReport("console.error: " + Array.prototype.join.call(arguments, " "));
    original.apply(console, arguments);
  };
})();
</script>
<style>
body { font-family: system-ui, sans-serif; margin: 12px; background: #fafafa; color: #222; }
h1 { font-size: 18px; margin: 0 0 6px 0; }
#viewer-info { font-size: 13px; color: #555; margin-bottom: 8px; }
#viewer-errors { display: none; white-space: pre-wrap; color: #b00; border: 1px solid #b00;
  padding: 6px; margin-bottom: 8px; }
#controls { display: flex; flex-wrap: wrap; gap: 12px; align-items: center; margin: 8px 0;
  font-size: 13px; }
#controls input[type=range] { width: 320px; }
#panels { display: flex; flex-wrap: wrap; gap: 10px; }
.panel { background: #fff; border: 1px solid #ccc; padding: 6px; }
.panel h2 { font-size: 14px; margin: 0 0 2px 0; }
.panel .stats { font-size: 12px; color: #555; margin-bottom: 4px; }
.legend { font-size: 12px; color: #555; margin: 6px 0; }
.legend span { margin-right: 12px; }
#curve { background: #fff; border: 1px solid #ccc; margin-top: 10px; cursor: crosshair; }
#viewer-status { font-size: 11px; color: #888; }
</style>
</head>
<body>
<h1>__CVGNN_TITLE__</h1>
<div id="viewer-errors"></div>
<div id="viewer-info"></div>
<div id="controls">
  <button id="play">pause</button>
  <input id="scrub" type="range" min="0" max="0" value="0" step="1">
  <span id="time">t = 0.00 s</span>
  <label>speed <select id="speed">
    <option value="0.1">0.1x</option><option value="0.25">0.25x</option>
    <option value="0.5">0.5x</option><option value="1" selected>1x</option>
    <option value="2">2x</option><option value="4">4x</option></select></label>
  <label><input id="edges" type="checkbox"> communication edges</label>
  <label><input id="axes" type="checkbox" checked> body-frame axes</label>
  <label><input id="arrows" type="checkbox" checked> velocities</label>
  <label>view <select id="view">
    <option value="episode" selected>follow the centroid, zoom fixed over the episode</option>
    <option value="frame">fit every frame</option></select></label>
  <label><input id="loop" type="checkbox"> loop</label>
</div>
<div class="legend"><span style="color:#222">&#9679; agent</span>
  <span style="color:#c0c">&#8594; velocity (0.1 s of travel)</span>
  <span style="color:#d22">&#8212; body x axis</span><span style="color:#2a2">&#8212; body y axis</span>
  <span style="color:#99b">&#8212; edge |p<sub>i</sub> - p<sub>j</sub>| &lt; R</span>
  <span>(space: play / pause, arrows: step)</span></div>
<div id="panels"></div>
<canvas id="curve" width="1040" height="230"></canvas>
<div id="viewer-status"></div>
<script type="application/json" id="cvgnn-data">__CVGNN_DATA__</script>
<script>
(function () {
  "use strict";
  var data = JSON.parse(document.getElementById("cvgnn-data").textContent);
  var N = data.num_agents, steps = data.steps, dt = data.dt, R = data.comm_radius;
  var frameSteps = data.frame_steps, F = frameSteps.length, runs = data.runs;
  var METRIC = data.metric || "velocity variance";  // the curve: a task's error for other tasks
  var COLORS = ["#000000", "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b",
                "#e377c2"];
  // Square panels side by side, as large as the window allows (within 260..440 pixels).
  var PANEL = Math.max(260, Math.min(440, Math.floor((window.innerWidth - 30) / runs.length) - 24));
  var drawn = runs.map(function () { return 0; });
  var current = 0;  // frame index

  document.getElementById("viewer-info").textContent =
      N + " agents, seed " + data.seed + ", " + steps + " steps of " + dt + " s (" +
      (steps * dt).toFixed(2) + " s), communication radius R = " + R + "; " + F +
      " frames (" + (data.every === 1 ? "every step" : "every " + data.every + " steps" +
      (steps % data.every ? " and the last" : "")) + "); numbers rounded to 4 significant digits";

  // Centroid and extent of run k at frame f (positions only).
  function centroid(k, f) {
    var s = runs[k].frames[f], cx = 0, cy = 0;
    for (var i = 0; i < N; ++i) { cx += s[5 * i]; cy += s[5 * i + 1]; }
    return [cx / N, cy / N];
  }
  function extent(k, f) {
    var s = runs[k].frames[f], c = centroid(k, f), r = 0;
    for (var i = 0; i < N; ++i)
      r = Math.max(r, Math.abs(s[5 * i] - c[0]), Math.abs(s[5 * i + 1] - c[1]));
    return Math.max(r, 0.5 * R);
  }
  var episodeExtent = runs.map(function (run, k) {
    var r = 0;
    for (var f = 0; f < F; ++f) r = Math.max(r, extent(k, f));
    return r;
  });

  var panels = runs.map(function (run, k) {
    var div = document.createElement("div");
    div.className = "panel";
    var h = document.createElement("h2");
    h.textContent = run.name;
    h.style.color = COLORS[k % COLORS.length];
    var stats = document.createElement("div");
    stats.className = "stats";
    var canvas = document.createElement("canvas");
    canvas.width = PANEL; canvas.height = PANEL;
    canvas.className = "swarm";
    div.appendChild(h); div.appendChild(stats); div.appendChild(canvas);
    document.getElementById("panels").appendChild(div);
    return {canvas: canvas, ctx: canvas.getContext("2d"), stats: stats};
  });

  function drawPanel(k, f) {
    var p = panels[k], ctx = p.ctx, s = runs[k].frames[f];
    var W = p.canvas.width, H = p.canvas.height;
    var c = centroid(k, f);
    var half = (document.getElementById("view").value === "frame" ? extent(k, f)
                                                                   : episodeExtent[k]) * 1.08;
    var scale = (Math.min(W, H) / 2) / half;
    function X(x) { return W / 2 + (x - c[0]) * scale; }
    function Y(y) { return H / 2 - (y - c[1]) * scale; }
    ctx.clearRect(0, 0, W, H);
    ctx.fillStyle = "#fff";
    ctx.fillRect(0, 0, W, H);
    if (document.getElementById("edges").checked) {
      ctx.strokeStyle = "rgba(120,120,170,0.45)";
      ctx.lineWidth = 1;
      ctx.beginPath();
      var R2 = R * R;
      for (var i = 0; i < N; ++i)
        for (var j = i + 1; j < N; ++j) {
          var dx = s[5 * i] - s[5 * j], dy = s[5 * i + 1] - s[5 * j + 1];
          if (dx * dx + dy * dy < R2) {
            ctx.moveTo(X(s[5 * i]), Y(s[5 * i + 1]));
            ctx.lineTo(X(s[5 * j]), Y(s[5 * j + 1]));
          }
        }
      ctx.stroke();
    }
    var axes = document.getElementById("axes").checked;
    var arrows = document.getElementById("arrows").checked;
    var axisPx = Math.max(4, Math.min(10, 0.12 * scale));
    var count = 0;
    for (var a = 0; a < N; ++a) {
      var x = X(s[5 * a]), y = Y(s[5 * a + 1]);
      var vx = s[5 * a + 2], vy = s[5 * a + 3], th = s[5 * a + 4];
      if (arrows) {
        // 0.1 s of travel at the agent's velocity.
        var ex = x + 0.1 * vx * scale, ey = y - 0.1 * vy * scale;
        ctx.strokeStyle = "#c0c"; ctx.lineWidth = 1.2;
        ctx.beginPath(); ctx.moveTo(x, y); ctx.lineTo(ex, ey); ctx.stroke();
        var ang = Math.atan2(ey - y, ex - x), len = Math.hypot(ex - x, ey - y);
        if (len > 4) {
          ctx.beginPath();
          ctx.moveTo(ex, ey);
          ctx.lineTo(ex - 4 * Math.cos(ang - 0.4), ey - 4 * Math.sin(ang - 0.4));
          ctx.moveTo(ex, ey);
          ctx.lineTo(ex - 4 * Math.cos(ang + 0.4), ey - 4 * Math.sin(ang + 0.4));
          ctx.stroke();
        }
      }
      if (axes) {
        // Body frame rotated by theta: x axis (cos, sin), y axis (-sin, cos); canvas y points down.
        var cs = Math.cos(th), sn = Math.sin(th);
        ctx.lineWidth = 1.4;
        ctx.strokeStyle = "#d22";
        ctx.beginPath(); ctx.moveTo(x, y); ctx.lineTo(x + axisPx * cs, y - axisPx * sn); ctx.stroke();
        ctx.strokeStyle = "#2a2";
        ctx.beginPath(); ctx.moveTo(x, y); ctx.lineTo(x - axisPx * sn, y - axisPx * cs); ctx.stroke();
      }
      ctx.fillStyle = "#222";
      ctx.beginPath(); ctx.arc(x, y, 2.5, 0, 2 * Math.PI); ctx.fill();
      ++count;
    }
    // Scale bar: one communication radius.
    ctx.strokeStyle = "#444"; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.moveTo(10, H - 12); ctx.lineTo(10 + R * scale, H - 12); ctx.stroke();
    ctx.fillStyle = "#444"; ctx.font = "11px sans-serif";
    ctx.fillText("R = " + R, 12, H - 16);
    drawn[k] = count;
    var step = frameSteps[f];
    p.stats.textContent = METRIC + " " + runs[k].variance[step].toPrecision(3) + " at t = " +
        (step * dt).toFixed(2) + " s; final " + runs[k].final_variance.toPrecision(3) +
        ", cost " + runs[k].cost.toPrecision(4);
  }

  // The velocity-variance curves (log scale) with a cursor at the shown step.
  var curve = document.getElementById("curve"), cctx = curve.getContext("2d");
  var margin = {l: 62, r: 280, t: 12, b: 34};
  var lo = Infinity, hi = -Infinity;
  runs.forEach(function (run) {
    run.variance.forEach(function (v) {
      if (v > 0) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
    });
  });
  if (!(lo < Infinity)) { lo = 1e-6; hi = 1; }
  var logLo = Math.floor(Math.log10(lo)), logHi = Math.ceil(Math.log10(hi));
  if (logHi <= logLo) logHi = logLo + 1;
  function curveX(step) {
    return margin.l + (curve.width - margin.l - margin.r) * (steps > 0 ? step / steps : 0);
  }
  function curveY(v) {
    var l = Math.log10(Math.max(v, Math.pow(10, logLo)));
    return margin.t + (curve.height - margin.t - margin.b) * (logHi - l) / (logHi - logLo);
  }
  function drawCurve(step) {
    var W = curve.width, H = curve.height;
    cctx.clearRect(0, 0, W, H);
    cctx.fillStyle = "#fff"; cctx.fillRect(0, 0, W, H);
    cctx.font = "11px sans-serif"; cctx.fillStyle = "#444"; cctx.strokeStyle = "#ddd";
    cctx.lineWidth = 1;
    for (var e = logLo; e <= logHi; ++e) {
      var y = curveY(Math.pow(10, e));
      cctx.beginPath(); cctx.moveTo(margin.l, y); cctx.lineTo(W - margin.r, y); cctx.stroke();
      cctx.fillText("1e" + e, 26, y + 4);
    }
    var ticks = 5;
    for (var t = 0; t <= ticks; ++t) {
      var s = Math.round(steps * t / ticks), x = curveX(s);
      cctx.fillText((s * dt).toFixed(2), x - 10, H - margin.b + 14);
    }
    cctx.fillText("time [s]", (margin.l + W - margin.r) / 2 - 20, H - 4);
    cctx.save(); cctx.translate(14, H / 2 + 44); cctx.rotate(-Math.PI / 2);
    cctx.fillText(METRIC, 0, 0); cctx.restore();
    runs.forEach(function (run, k) {
      cctx.strokeStyle = COLORS[k % COLORS.length]; cctx.lineWidth = 1.6;
      cctx.beginPath();
      for (var i = 0; i < run.variance.length; ++i) {
        var px = curveX(i), py = curveY(run.variance[i]);
        if (i === 0) cctx.moveTo(px, py); else cctx.lineTo(px, py);
      }
      cctx.stroke();
      cctx.fillStyle = COLORS[k % COLORS.length];
      var label = run.name.length > 44 ? run.name.slice(0, 43) + "\u2026" : run.name;
      cctx.fillText(label, W - margin.r + 8, margin.t + 14 + 16 * k);
    });
    cctx.strokeStyle = "#888"; cctx.lineWidth = 1;
    cctx.strokeRect(margin.l, margin.t, W - margin.l - margin.r, H - margin.t - margin.b);
    var cx = curveX(step);
    cctx.strokeStyle = "#f80"; cctx.lineWidth = 2;
    cctx.beginPath(); cctx.moveTo(cx, margin.t); cctx.lineTo(cx, H - margin.b); cctx.stroke();
  }

  var scrub = document.getElementById("scrub");
  scrub.max = String(F - 1);
  function draw() {
    for (var k = 0; k < runs.length; ++k) drawPanel(k, current);
    drawCurve(frameSteps[current]);
    scrub.value = String(current);
    document.getElementById("time").textContent =
        "t = " + (frameSteps[current] * dt).toFixed(2) + " s (step " + frameSteps[current] + ")";
    document.getElementById("viewer-status").textContent =
        "frames=" + F + " agents=" + drawn.join(",") + " runs=" + runs.length + " frame=" +
        current + " errors=" + window.cvgnnErrors.length;
  }

  // Playback: real time times the speed; the shown frame is the last one at or before the step.
  var playing = true, playStep = 0, lastTime = null;
  var playButton = document.getElementById("play");
  function frameAt(step) {
    var lo = 0, hi = F - 1;
    while (lo < hi) {
      var mid = (lo + hi + 1) >> 1;
      if (frameSteps[mid] <= step) lo = mid; else hi = mid - 1;
    }
    return lo;
  }
  function seek(f) {
    current = Math.max(0, Math.min(F - 1, f));
    playStep = frameSteps[current];
    draw();
  }
  function setPlaying(on) {
    playing = on;
    playButton.textContent = on ? "pause" : "play";
    lastTime = null;
    if (on && current === F - 1) seek(0);
    if (on) requestAnimationFrame(tick);
  }
  function tick(time) {
    if (!playing) return;
    if (lastTime !== null) {
      playStep += (time - lastTime) / 1000 / dt * Number(document.getElementById("speed").value);
      var f = frameAt(Math.floor(playStep));
      if (playStep >= steps) {
        if (document.getElementById("loop").checked) { playStep = 0; f = 0; }
        else { current = F - 1; draw(); setPlaying(false); return; }
      }
      if (f !== current) { current = f; draw(); }
    }
    lastTime = time;
    requestAnimationFrame(tick);
  }
  playButton.addEventListener("click", function () { setPlaying(!playing); });
  scrub.addEventListener("input", function () { seek(Number(scrub.value)); });
  ["edges", "axes", "arrows", "view"].forEach(function (id) {
    document.getElementById(id).addEventListener("change", draw);
  });
  function seekCurve(e) {
    var rect = curve.getBoundingClientRect();
    var x = (e.clientX - rect.left) * curve.width / rect.width;
    var frac = (x - margin.l) / (curve.width - margin.l - margin.r);
    seek(frameAt(Math.round(Math.max(0, Math.min(1, frac)) * steps)));
  }
  var dragging = false;
  curve.addEventListener("mousedown", function (e) { dragging = true; seekCurve(e); });
  window.addEventListener("mouseup", function () { dragging = false; });
  curve.addEventListener("mousemove", function (e) { if (dragging) seekCurve(e); });
  document.addEventListener("keydown", function (e) {
    if (e.target.tagName === "SELECT" || e.target.tagName === "INPUT" && e.target.type === "range")
      return;
    if (e.key === " ") { setPlaying(!playing); e.preventDefault(); }
    else if (e.key === "ArrowRight") { setPlaying(false); seek(current + 1); }
    else if (e.key === "ArrowLeft") { setPlaying(false); seek(current - 1); }
  });

  // #frame=K (or #frame=last) opens paused at that frame; #edges shows the edges.
  var hash = window.location.hash.slice(1).split("&");
  var start = null;
  hash.forEach(function (part) {
    var kv = part.split("=");
    if (kv[0] === "frame") start = kv[1] === "last" ? F - 1 : Number(kv[1]);
    if (kv[0] === "edges") document.getElementById("edges").checked = true;
  });
  if (start !== null && isFinite(start)) { seek(start); setPlaying(false); }
  else { seek(0); setPlaying(true); }
  // Errors reported before the body existed.
  if (window.cvgnnErrors.length) {
    var el = document.getElementById("viewer-errors");
    el.textContent = window.cvgnnErrors.join("\n");
    el.style.display = "block";
  }
})();
</script>
</body>
</html>
)cvgnnpage";

}  // namespace cvgnn::sim::detail
