// bidil-drive live dashboard: polls /api/state (5 Hz) and draws each session's latest camera
// frame with the predicted steering, its numbers and a latency chart. No external assets.
"use strict";
const POLL_MS = 200;
const STEER_DEG = 25;  // the simulator's steering range at |steering| = 1
const views = new Map();

function view(sid) {
  if (views.has(sid)) return views.get(sid);
  const node = document.getElementById("session-template").content.firstElementChild.cloneNode(true);
  node.dataset.sid = sid;
  node.querySelector(".sid").textContent = "session " + sid;
  document.getElementById("sessions").appendChild(node);
  const v = {node, img: new Image(), steering: 0};
  v.img.onload = () => drawCamera(v);
  views.set(sid, v);
  return v;
}

function drawCamera(v) {
  const c = v.node.querySelector(".camera"), g = c.getContext("2d");
  g.drawImage(v.img, 0, 0, c.width, c.height);
  // the predicted steering: a wheel arc at the bottom, and the heading it asks for
  const cx = c.width / 2, cy = c.height - 8, r = 70;
  const a = -Math.PI / 2 + v.steering * STEER_DEG * Math.PI / 180 * 2;
  g.lineWidth = 4;
  g.strokeStyle = "rgba(255,255,255,0.5)";
  g.beginPath(); g.arc(cx, cy, r, Math.PI * 1.15, Math.PI * 1.85); g.stroke();
  g.strokeStyle = "#ff922b";
  g.beginPath(); g.moveTo(cx, cy); g.lineTo(cx + r * Math.cos(a), cy + r * Math.sin(a)); g.stroke();
  g.fillStyle = "#ff922b"; g.font = "bold 14px system-ui";
  g.fillText("steer " + v.steering.toFixed(3), 8, 18);
}

function drawChart(v, latencies) {
  const c = v.node.querySelector(".chart"), g = c.getContext("2d");
  g.clearRect(0, 0, c.width, c.height);
  const top = Math.max(5, ...latencies) * 1.15;
  g.strokeStyle = "#2b3540"; g.fillStyle = "#a8b3bd"; g.font = "11px system-ui"; g.lineWidth = 1;
  for (const y of [0, top / 2, top]) {
    const py = c.height - 14 - (c.height - 28) * y / top;
    g.beginPath(); g.moveTo(34, py); g.lineTo(c.width, py); g.stroke();
    g.fillText(y.toFixed(1), 2, py + 4);
  }
  g.fillText("server latency, ms (last " + latencies.length + " frames)", 40, 12);
  g.strokeStyle = "#74c0fc"; g.lineWidth = 1.5; g.beginPath();
  latencies.forEach((y, i) => {
    const px = 34 + (c.width - 36) * i / Math.max(1, latencies.length - 1);
    const py = c.height - 14 - (c.height - 28) * y / top;
    i ? g.lineTo(px, py) : g.moveTo(px, py);
  });
  g.stroke();
}

function show(s) {
  const v = view(s.sid), q = (k) => v.node.querySelector(k);
  v.steering = s.steering;
  q(".steering").textContent = s.steering.toFixed(3) + " (" + (s.steering * STEER_DEG).toFixed(1) + "°)";
  q(".throttle").textContent = s.throttle.toFixed(3);
  q(".speed").textContent = s.speed.toFixed(1) + " mph";
  q(".frames").textContent = s.frames;
  q(".fps").textContent = s.frames_per_s.toFixed(1);
  q(".latency").textContent = s.latency_ms_p50 === null ? "–" :
    s.latency_ms_p50.toFixed(2) + " / " + s.latency_ms_p99.toFixed(2) + " ms";
  q(".bad").textContent = s.errors + " / " + s.manual;
  if (s.frames > 0) v.img.src = "/api/frame/" + encodeURIComponent(s.sid) + ".jpg?n=" + s.frames;
  drawChart(v, s.recent_latency_ms);
}

async function poll() {
  try {
    const state = await (await fetch("/api/state", {cache: "no-store"})).json();
    document.getElementById("model").textContent =
      state.model + " · " + state.arch + " · time unit " + state.time_unit + " · set speed " + state.set_speed_mph + " mph";
    document.getElementById("totals").textContent =
      state.sessions.length + " session(s) · " + state.frames + " frames · " + state.errors + " bad · up " + state.uptime_s + " s";
    const live = new Set(state.sessions.map((s) => s.sid));
    for (const [sid, v] of views) if (!live.has(sid)) { v.node.remove(); views.delete(sid); }
    document.getElementById("empty").hidden = live.size > 0;
    state.sessions.forEach(show);
  } catch (e) {
    document.getElementById("model").textContent = "server unreachable: " + e;
  }
  setTimeout(poll, POLL_MS);
}
poll();
