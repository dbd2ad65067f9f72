// windcontrol emulator page: cq–λ curve with the operating point (red), time series, wind and load control,
// start/stop/e-stop, logging with download, loop rate/jitter/comm-error status.
"use strict";
const qs = new URLSearchParams(location.search);
const token = qs.get("token");
const tq = token ? ("?token=" + encodeURIComponent(token)) : "";
// the page's CSRF token (put into the page by the server): the websocket must present it
const csrf = document.querySelector('meta[name="csrf-token"]').content;
const $ = (id) => document.getElementById(id);
const N = 600;
let ws = null, lastMsg = 0, lastPlot = 0, plotEvery = 250, windMax = 20, lastAnswer = null;
const series = { t: [], omega: [], qa: [], qc: [], qg: [], p: [] };

function layout(title, ytitle) {
  return { title: { text: title, font: { size: 13 } }, margin: { l: 50, r: 10, t: 30, b: 35 },
           xaxis: { title: { text: "t [s]" } }, yaxis: { title: { text: ytitle } }, showlegend: true,
           legend: { orientation: "h", y: -0.25 } };
}

async function init() {
  const curve = await (await fetch("/api/curve" + tq)).json();
  windMax = curve.wind_max;
  for (const el of [$("wind-slider"), $("wind-number")]) { el.max = windMax; }
  if (curve.loads) {
    const sel = $("load-select");
    for (const r of curve.loads) { const o = document.createElement("option"); o.value = r; o.textContent = r; sel.appendChild(o); }
    $("load-control").hidden = false;
  }
  if (curve.logging) {
    $("log-download").href = "/api/log?format=csv" + (token ? "&token=" + encodeURIComponent(token) : "");
    $("log-download-parquet").href = "/api/log?format=parquet" + (token ? "&token=" + encodeURIComponent(token) : "");
    $("log-control").hidden = false;
  }
  Plotly.newPlot("curve", [
    { x: curve.tsr, y: curve.cq, mode: "lines", name: "cq(λ)", line: { color: "#1f77b4" } },
    { x: [0], y: [0], mode: "markers", name: "operating point", marker: { color: "red", size: 12 } },
  ], Object.assign(layout("cq–λ", "cq [-]"), { xaxis: { title: { text: "λ [-]" } } }), { staticPlot: false });
  Plotly.newPlot("speed", [{ x: [], y: [], mode: "lines", name: "ω [rad/s]" }], layout("rotor speed", "ω [rad/s]"));
  Plotly.newPlot("torque", [
    { x: [], y: [], mode: "lines", name: "aero" }, { x: [], y: [], mode: "lines", name: "commanded" },
    { x: [], y: [], mode: "lines", name: "measured gen" }], layout("torque", "Q [N m]"));
  Plotly.newPlot("power", [{ x: [], y: [], mode: "lines", name: "P [W]" }], layout("electrical power", "P [W]"));
  connect();
  setInterval(watchdog, 200);
}

function connect() {
  const proto = location.protocol === "https:" ? "wss://" : "ws://";
  ws = new WebSocket(proto + location.host + "/ws" + (tq ? tq + "&" : "?") + "csrf=" + encodeURIComponent(csrf));
  ws.onmessage = (ev) => { lastMsg = Date.now(); onMessage(JSON.parse(ev.data)); };
  ws.onclose = () => { setLoop(false, "DASHBOARD DISCONNECTED"); setTimeout(connect, 1000); };
}

function watchdog() { if (Date.now() - lastMsg > 1000) { setLoop(false, "NO DATA"); } }

function setLoop(alive, text) {
  const el = $("loop-status");
  el.textContent = text || (alive ? "LOOP ALIVE" : "LOOP DEAD");
  el.className = "badge " + (alive ? "alive" : "dead");
}

function push(arr, v) { arr.push(v); if (arr.length > N) { arr.shift(); } }

function onMessage(m) {
  if (m.type === "error" || m.type === "info") { $("message").textContent = m.message; return; }
  if (m.type !== "status") { return; }
  setLoop(m.alive);
  $("pid-value").textContent = m.loop_pid === null ? "–" : m.loop_pid;
  if (m.rig && m.rig.load !== null) { $("load-value").textContent = m.rig.load; }
  for (const a of (m.answers || [])) {  // the loop's answers to commands: show new refusals (e.g. start while tripped)
    if (lastAnswer !== null && a.n > lastAnswer && a.type === "error") { $("message").textContent = a.message; }
  }
  if (m.answers && m.answers.length) { lastAnswer = Math.max(lastAnswer || 0, ...m.answers.map((a) => a.n)); }
  else if (lastAnswer === null) { lastAnswer = 0; }
  const s = m.sample;
  const rig = $("rig-status");
  rig.textContent = m.speed_live ? "RIG ANSWERS" : "RIG SILENT";
  rig.className = "badge " + (m.speed_live ? "ok" : "dead");
  if (!s) { return; }
  const tr = $("trip-status");
  tr.textContent = s.tripped ? ("TRIPPED: " + s.trip_cause) : "OK";
  tr.className = "badge " + (s.tripped ? "trip" : "ok");
  tr.title = s.trip_message || "";
  $("wind-value").textContent = s.wind.toFixed(2);
  // a speed the drive did not just report (rig silent, or the loop dead) is never shown as live
  $("omega-value").textContent = m.speed_live ? s.omega.toFixed(2) : "–";
  $("tsr-value").textContent = m.speed_live ? s.tsr.toFixed(3) : "–";
  $("power-value").textContent = m.speed_live ? s.power.toFixed(1) : "–";
  $("late-value").textContent = (s.lateness * 1e3).toFixed(2);
  $("overrun-value").textContent = s.overruns;
  const c = s.comm_errors || {};
  $("comm-value").textContent = (c.drive_timeouts || 0) + " / " + (c.drive_checksum_errors || 0);
  $("meter-value").textContent = s.meter_errors === undefined ? "–" : s.meter_errors;
  const tm = s.timing || {};
  if (tm.rate !== undefined) {
    $("rate-value").textContent = tm.rate.toFixed(1);
    $("jitter-value").textContent = (tm.jitter_p99 * 1e3).toFixed(2);
    $("jitter-max-value").textContent = (tm.jitter_max * 1e3).toFixed(2);
  }
  const rs = $("run-status");
  const running = s.running !== false;
  rs.textContent = running ? "RUNNING" : "STOPPED";
  rs.className = "badge " + (running ? "ok" : "stopped");
  const lg = s.logging || {};
  $("log-status").textContent = lg.active ? ("on: " + lg.name + " (" + lg.rows + " rows)")
    : (lg.name ? ("off (last: " + lg.name + ", " + lg.rows + " rows)") : "off");
  if (!m.alive || !m.speed_live) { return; }
  push(series.t, s.t); push(series.omega, s.omega); push(series.qa, s.torque_aero);
  push(series.qc, s.torque_cmd); push(series.qg, s.torque_gen); push(series.p, s.power);
  // redraw the plots at most 4 times a second, and never more than a fifth of the time: on a loaded machine a
  // redraw can take long, and messages must not queue up behind redraws (the page would lag further and further)
  const now = Date.now();
  if (now - lastPlot < plotEvery) { return; }
  const t0 = performance.now();
  Plotly.restyle("curve", { x: [[s.tsr]], y: [[s.cq]] }, [1]);
  Plotly.restyle("speed", { x: [series.t], y: [series.omega] }, [0]);
  Plotly.restyle("torque", { x: [series.t, series.t, series.t], y: [series.qa, series.qc, series.qg] }, [0, 1, 2]);
  Plotly.restyle("power", { x: [series.t], y: [series.p] }, [0]);
  lastPlot = Date.now();
  plotEvery = Math.min(1000, Math.max(250, 5 * (performance.now() - t0)));  // never more than 1 s behind
}

function send(cmd) {
  if (ws && ws.readyState === WebSocket.OPEN) { ws.send(JSON.stringify(cmd)); $("message").textContent = ""; }
  else { $("message").textContent = "not connected"; }
}

function setWind(v) {
  const w = Number(v);
  if (!Number.isFinite(w) || w < 0 || w > windMax) {
    $("message").textContent = "wind: expected 0–" + windMax + " m/s, found " + v; return;
  }
  $("wind-slider").value = w; $("wind-number").value = w;
  send({ cmd: "wind", value: w });
}

$("wind-slider").addEventListener("change", (e) => setWind(e.target.value));
$("wind-number").addEventListener("change", (e) => setWind(e.target.value));
$("wind-set").addEventListener("click", () => setWind($("wind-number").value));
$("estop").addEventListener("click", () => send({ cmd: "estop" }));
$("reset").addEventListener("click", () => send({ cmd: "reset" }));
$("start").addEventListener("click", () => send({ cmd: "start" }));
$("halt").addEventListener("click", () => send({ cmd: "halt" }));
$("load-set").addEventListener("click", () => send({ cmd: "load", value: Number($("load-select").value) }));
$("spin").addEventListener("click", () => send({ cmd: "spin" }));
$("log-start").addEventListener("click", () => send({ cmd: "log_start" }));
$("log-stop").addEventListener("click", () => send({ cmd: "log_stop" }));
init();
