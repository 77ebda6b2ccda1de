// The swarm-gcs live view: follows a run over the service's WebSocket (?run=ID, or the run flying
// now), or replays a finished one from its tlogs (?replay=ID). One renderer for both: a replay
// builds the very frames the live feed sends (gcs/service/live.py documents them).
//
// Written by hand on a 2-D canvas rather than with a plotting or map library: what it draws is a
// few hundred shapes and two line series per frame, which a canvas redraws whole in about a
// millisecond for 128 vehicles (its paths batched by colour), and nothing is to be vendored,
// fetched from a CDN or built.
// Positions are ENU metres of the mission frame; the top view keeps north up and east right.
"use strict";

const params = new URLSearchParams(location.search);
const token = params.get("token");
const TEAM_COLOURS = ["#1e88e5", "#43a047", "#8e24aa", "#f4511e", "#00897b", "#6d4c41", "#3949ab", "#c0ca33"];
const ERROR_WINDOW_S = 120;
const TRAIL = 60;

function withToken(path) {
  return token ? path + (path.includes("?") ? "&" : "?") + "token=" + encodeURIComponent(token) : path;
}

// What the page shows, and what tests and measurements read (window.viewState, window.viewStats).
const view = {
  scene: null, frame: null, bounds: null, names: {}, rows: {}, trails: {},
  history: [], eventsShown: -1, drawn: false,
};
window.viewState = { scene: false, status: null, phase: null, t_s: null, vehicles: {}, first: {}, events: [] };
window.viewStats = {
  frames: 0, fps: 0, lag_ms_mean: null, lag_ms_p95: null, lag_ms_max: null, render_ms_mean: null, state_age_ms_mean: null,
};
const stamps = [], lags = [], renders = [], ages = [], costs = [];

// --- scene --------------------------------------------------------------------------------------

function setScene(scene) {
  view.scene = scene;
  view.names = {};
  for (const v of scene.vehicles) view.names[v.sysid] = v.name;
  const xs = [], ys = [];
  const add = (p) => { xs.push(p[0]); ys.push(p[1]); };
  scene.vehicles.forEach((v) => add(v.start_m));
  scene.paths_m.forEach((path) => path.forEach(add));
  for (const o of scene.obstacles) {
    if (o.kind === "circle") { add([o.center_m[0] - o.radius_m, o.center_m[1] - o.radius_m]); add([o.center_m[0] + o.radius_m, o.center_m[1] + o.radius_m]); }
    else if (o.kind === "segment") { add(o.start_m); add(o.end_m); }
    else o.vertices_m.forEach(add);
  }
  const pad = 4;
  view.bounds = { x0: Math.min(...xs) - pad, x1: Math.max(...xs) + pad, y0: Math.min(...ys) - pad, y1: Math.max(...ys) + pad };
  buildTable(scene.vehicles.map((v) => v.sysid));
  window.viewState.scene = true;
}

function buildTable(sysids) {
  const body = document.querySelector("#table tbody");
  body.textContent = "";
  view.rows = {};
  for (const sysid of sysids) {
    const tr = document.createElement("tr");
    const cells = [];
    for (let i = 0; i < 8; i++) { const td = document.createElement("td"); tr.appendChild(td); cells.push(td); }
    cells[0].textContent = sysid;
    cells[1].textContent = view.names[sysid] || "";
    body.appendChild(tr);
    view.rows[sysid] = { cells, text: new Array(8).fill(null) };
  }
}

// --- the transform ------------------------------------------------------------------------------

function grow(vehicles) {  // the view widens to keep every vehicle in sight, never shrinks
  const b = view.bounds;
  for (const v of vehicles) {
    const [x, y] = v.pos_m;
    if (x < b.x0 + 1) b.x0 = x - 4; if (x > b.x1 - 1) b.x1 = x + 4;
    if (y < b.y0 + 1) b.y0 = y - 4; if (y > b.y1 - 1) b.y1 = y + 4;
  }
}

function transform(canvas) {
  const b = view.bounds;
  const scale = Math.min(canvas.width / (b.x1 - b.x0), canvas.height / (b.y1 - b.y0));
  const ox = (canvas.width - scale * (b.x1 - b.x0)) / 2, oy = (canvas.height - scale * (b.y1 - b.y0)) / 2;
  return { scale, x: (x) => ox + (x - b.x0) * scale, y: (y) => canvas.height - oy - (y - b.y0) * scale };
}

// --- drawing ------------------------------------------------------------------------------------

function obstaclePath(ctx, t, o) {
  ctx.beginPath();
  if (o.kind === "circle") ctx.arc(t.x(o.center_m[0]), t.y(o.center_m[1]), o.radius_m * t.scale, 0, 2 * Math.PI);
  else if (o.kind === "segment") { ctx.moveTo(t.x(o.start_m[0]), t.y(o.start_m[1])); ctx.lineTo(t.x(o.end_m[0]), t.y(o.end_m[1])); }
  else { o.vertices_m.forEach((p, i) => (i ? ctx.lineTo(t.x(p[0]), t.y(p[1])) : ctx.moveTo(t.x(p[0]), t.y(p[1])))); ctx.closePath(); }
}

function drawObstacles(ctx, t) {
  const margin = view.scene.obstacle_margin_m * t.scale;
  ctx.lineJoin = "round";
  for (const o of view.scene.obstacles) {  // the margin as a halo round the obstacle
    obstaclePath(ctx, t, o);
    const core = o.kind === "segment" ? Math.max(o.thickness_m * t.scale, 2) : 0;
    ctx.strokeStyle = o.unmapped ? "rgba(239,108,0,0.25)" : "rgba(120,120,120,0.25)";
    ctx.lineWidth = 2 * margin + core;
    ctx.stroke();
    if (o.kind !== "segment") { ctx.fillStyle = o.unmapped ? "rgba(239,108,0,0.25)" : "rgba(120,120,120,0.25)"; ctx.fill(); }
  }
  for (const o of view.scene.obstacles) {
    obstaclePath(ctx, t, o);
    ctx.setLineDash(o.unmapped ? [5, 4] : []);
    ctx.strokeStyle = o.unmapped ? "#ef6c00" : "#555";
    ctx.lineWidth = o.kind === "segment" ? Math.max(o.thickness_m * t.scale, 2) : 1.5;
    ctx.stroke();
    if (o.kind !== "segment") { ctx.fillStyle = o.unmapped ? "rgba(239,108,0,0.35)" : "#9e9e9e"; ctx.fill(); }
    ctx.setLineDash([]);
  }
}

function drawPaths(ctx, t) {
  ctx.setLineDash([6, 5]);
  ctx.strokeStyle = "#90caf9";
  ctx.lineWidth = 2;
  for (const path of view.scene.paths_m) {
    ctx.beginPath();
    path.forEach((p, i) => (i ? ctx.lineTo(t.x(p[0]), t.y(p[1])) : ctx.moveTo(t.x(p[0]), t.y(p[1]))));
    ctx.stroke();
    const goal = path[path.length - 1];
    ctx.strokeRect(t.x(goal[0]) - 5, t.y(goal[1]) - 5, 10, 10);
  }
  ctx.setLineDash([]);
  const fence = view.scene.geofence;
  if (fence) {
    ctx.strokeStyle = "#cfd8dc";
    ctx.strokeRect(t.x(fence.min_m[0]), t.y(fence.max_m[1]), (fence.max_m[0] - fence.min_m[0]) * t.scale, (fence.max_m[1] - fence.min_m[1]) * t.scale);
  }
}

function teamColour(team) { return team == null ? "#757575" : TEAM_COLOURS[team % TEAM_COLOURS.length]; }

// Batched by colour: one path per kind and team, not one per vehicle (128 vehicles made 500 strokes
// and 128 save/rotate/restore a frame; measured in headless Chromium, 128 vehicles: 4.3-6.6 ->
// 2.6-3.9 ms a frame with the status table's throttling below).
function drawVehicles(ctx, t, frame) {
  const byId = {};
  for (const v of frame.vehicles) byId[v.sysid] = v;
  const epoch = frame.epoch;
  const size = frame.vehicles.length > 64 ? 6 : 9;
  const byColour = (key) => { const groups = {}; for (const v of frame.vehicles) (groups[key(v)] = groups[key(v)] || []).push(v); return groups; };
  // Trails, then slots (where each follower should be, next to its team leader), then vehicles.
  ctx.lineWidth = 1;
  ctx.strokeStyle = "rgba(0,0,0,0.12)";
  ctx.beginPath();
  for (const v of frame.vehicles) {
    const trail = view.trails[v.sysid];
    if (!trail || trail.length < 2) continue;
    trail.forEach((p, i) => (i ? ctx.lineTo(t.x(p[0]), t.y(p[1])) : ctx.moveTo(t.x(p[0]), t.y(p[1]))));
  }
  ctx.stroke();
  for (const [team, members] of Object.entries(byColour((v) => v.team))) {
    ctx.strokeStyle = teamColour(team === "null" ? null : Number(team));
    ctx.beginPath();
    for (const v of members) {
      if (v.leader || v.team == null || !epoch.offsets_enu_m[v.sysid]) continue;
      const leader = byId[epoch.leader_of_team[v.team]];
      if (!leader) continue;
      const off = epoch.offsets_enu_m[v.sysid], offL = epoch.offsets_enu_m[leader.sysid];
      const sx = t.x(leader.pos_m[0] + off[0] - offL[0]), sy = t.y(leader.pos_m[1] + off[1] - offL[1]);
      ctx.rect(sx - size / 2, sy - size / 2, size, size);
      ctx.moveTo(sx, sy); ctx.lineTo(t.x(v.pos_m[0]), t.y(v.pos_m[1]));
    }
    ctx.stroke();
  }
  // Each vehicle an arrow along its heading (ENU yaw: 0 faces east, counter-clockwise; the canvas's
  // y points down), filled when armed, grey with a red outline when its link is lost.
  const glyph = (v) => {
    const x = t.x(v.pos_m[0]), y = t.y(v.pos_m[1]), r = v.leader ? size * 1.4 : size;
    const c = Math.cos(-v.yaw_rad), s = Math.sin(-v.yaw_rad);
    const at = (u, w) => [x + u * c - w * s, y + u * s + w * c];
    const points = [at(r, 0), at(-r * 0.7, r * 0.6), at(-r * 0.4, 0), at(-r * 0.7, -r * 0.6)];
    ctx.moveTo(...points[0]); for (const q of points.slice(1)) ctx.lineTo(...q); ctx.closePath();
  };
  const look = (v) => (v.link === "lost" ? "lost" : String(v.team));
  for (const [key, members] of Object.entries(byColour(look))) {
    ctx.fillStyle = key === "lost" ? "#bdbdbd" : teamColour(key === "null" ? null : Number(key));
    ctx.beginPath();
    for (const v of members) if (v.armed) glyph(v);
    ctx.fill();
    for (const width of [1, 2]) {  // followers' outlines, then the leaders' (thicker)
      ctx.strokeStyle = key === "lost" ? "#c62828" : "#263238";
      ctx.lineWidth = width;
      ctx.beginPath();
      for (const v of members) if (Boolean(v.leader) === (width === 2)) glyph(v);
      ctx.stroke();
    }
  }
  ctx.strokeStyle = "#263238"; ctx.lineWidth = 1.5;
  ctx.beginPath();
  for (const v of frame.vehicles) {
    if (!v.leader) continue;
    const x = t.x(v.pos_m[0]), y = t.y(v.pos_m[1]), r = size * 1.4 + 4;
    ctx.moveTo(x + r, y); ctx.arc(x, y, r, 0, 2 * Math.PI);
  }
  ctx.stroke();
  ctx.font = "10px system-ui";
  ctx.fillStyle = "#263238";
  for (const v of frame.vehicles) {
    const r = v.leader ? size * 1.4 : size;
    ctx.fillText(v.leader ? v.sysid + " L" : String(v.sysid), t.x(v.pos_m[0]) + r + 2, t.y(v.pos_m[1]) - r);
  }
}

function drawTop(frame) {
  const canvas = document.getElementById("top");
  const ctx = canvas.getContext("2d");
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  grow(frame.vehicles);
  const t = transform(canvas);
  drawPaths(ctx, t);
  drawObstacles(ctx, t);
  drawVehicles(ctx, t, frame);
  ctx.fillStyle = "#555";
  ctx.fillText("N ↑   10 m ─ " + Math.round(10 * t.scale) + " px", 8, 14);
}

function drawAltitude(frame) {
  const canvas = document.getElementById("altitude");
  const ctx = canvas.getContext("2d");
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  const n = frame.vehicles.length;
  const top = Math.max(5, ...frame.vehicles.map((v) => v.pos_m[2] + 1));
  const y = (z) => canvas.height - 16 - (z / top) * (canvas.height - 30);
  const w = (canvas.width - 40) / Math.max(n, 1);
  ctx.fillStyle = "#555"; ctx.font = "10px system-ui";
  ctx.fillText("altitude (m)", 4, 12);
  for (let z = 0; z <= top; z += Math.max(1, Math.round(top / 5))) { ctx.fillText(z, 4, y(z) + 3); ctx.fillRect(28, y(z), canvas.width - 30, 0.5); }
  frame.vehicles.forEach((v, i) => {
    ctx.fillStyle = v.link === "lost" ? "#bdbdbd" : teamColour(v.team);
    const x = 34 + i * w;
    ctx.fillRect(x, y(v.pos_m[2]), Math.max(w - 1, 1), y(0) - y(v.pos_m[2]));
    if (v.leader) { ctx.fillStyle = "#263238"; ctx.fillRect(x, y(v.pos_m[2]) - 3, Math.max(w - 1, 2), 3); }
  });
}

function median(values) { const s = values.slice().sort((a, b) => a - b); return s.length ? s[Math.floor(s.length / 2)] : null; }

function drawErrors(frame) {
  const canvas = document.getElementById("errors");
  const ctx = canvas.getContext("2d");
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  ctx.fillStyle = "#555"; ctx.font = "10px system-ui";
  ctx.fillText("formation error (m): max —, median ┄", 4, 12);
  const h = view.history;
  if (h.length < 2) return;
  const t1 = h[h.length - 1][0], t0 = Math.max(h[0][0], t1 - ERROR_WINDOW_S);
  const top = Math.max(0.1, ...h.filter((p) => p[0] >= t0).map((p) => p[1]));
  const x = (t) => 30 + ((t - t0) / Math.max(t1 - t0, 1e-3)) * (canvas.width - 36);
  const y = (e) => canvas.height - 14 - (e / top) * (canvas.height - 30);
  ctx.fillText(top.toFixed(2), 2, y(top) + 8); ctx.fillText("0", 2, y(0));
  ctx.fillText(t0.toFixed(0) + " s", 30, canvas.height - 2); ctx.fillText(t1.toFixed(0) + " s", canvas.width - 40, canvas.height - 2);
  for (const e of frame.events) {
    if (e.t_s == null || e.t_s < t0 || (e.kind !== "switch" && e.kind !== "fault" && e.kind !== "hold")) continue;
    ctx.strokeStyle = e.kind === "switch" ? "#1565c0" : "#c62828";
    ctx.beginPath(); ctx.moveTo(x(e.t_s), 16); ctx.lineTo(x(e.t_s), canvas.height - 14); ctx.stroke();
  }
  for (const [k, dash, colour] of [[1, [], "#c62828"], [2, [4, 3], "#1e88e5"]]) {
    ctx.setLineDash(dash); ctx.strokeStyle = colour; ctx.lineWidth = 1.5; ctx.beginPath();
    let started = false;
    for (const p of h) {
      if (p[0] < t0 || p[k] == null) continue;
      if (started) ctx.lineTo(x(p[0]), y(p[k])); else { ctx.moveTo(x(p[0]), y(p[k])); started = true; }
    }
    ctx.stroke();
  }
  ctx.setLineDash([]);
}

function setCell(row, i, text, cls) {
  if (row.text[i] === text) return;
  row.text[i] = text;
  row.cells[i].textContent = text;
  row.cells[i].className = cls || "";
}

// The status rows at most TABLE_PERIOD_MS apart (and at the last frame): a hundred rows' cells
// rewritten 20 times a second cost the page more layout than its canvases cost drawing, for
// figures no one reads at that rate; the canvases show every frame.
const TABLE_PERIOD_MS = 250;
let tableAt = -Infinity;

function updateTable(frame) {
  const now = performance.now();
  if (now - tableAt < TABLE_PERIOD_MS && frame.phase !== "done") return;
  tableAt = now;
  for (const v of frame.vehicles) {
    const row = view.rows[v.sysid];
    if (!row) continue;
    setCell(row, 2, v.team == null ? "-" : v.team + (v.leader ? " L" : ""));
    setCell(row, 3, v.outcome || v.mode, v.outcome && v.outcome !== "landed" ? "bad" : "");
    setCell(row, 4, v.armed ? "armed" : "-");
    setCell(row, 5, v.link, v.link === "lost" ? "bad" : v.link === "stale" ? "warn" : "");
    setCell(row, 6, v.pos_m[2].toFixed(2));
    setCell(row, 7, v.error_m == null ? "-" : v.error_m.toFixed(3), v.error_m > 1 ? "warn" : "");
  }
}

function updateEvents(frame) {
  if (frame.events.length === view.eventsShown) return;
  view.eventsShown = frame.events.length;
  const list = document.getElementById("events");
  list.textContent = "";
  for (const e of frame.events) {
    const li = document.createElement("li");
    li.className = e.kind;
    li.textContent = (e.t_s == null ? "" : e.t_s.toFixed(1) + " s  ") + e.kind + ": " + e.text;
    list.appendChild(li);
  }
  list.scrollTop = list.scrollHeight;
}

function updateHeader(frame) {
  const status = document.getElementById("status");
  status.textContent = frame.status; status.className = "badge " + frame.status;
  document.getElementById("phase").textContent = frame.phase;
  document.getElementById("clock").textContent = "t = " + (frame.t_s == null ? "-" : frame.t_s.toFixed(1) + " s");
  document.getElementById("formation").textContent = frame.epoch.formation + " (epoch " + frame.epoch.epoch + ")";
  const s = window.viewStats;
  document.getElementById("rate").textContent = s.fps.toFixed(1) + " Hz" + (s.lag_ms_mean == null ? "" : ", lag " + s.lag_ms_mean.toFixed(0) + " ms");
}

function remember(frame) {
  const errors = frame.vehicles.map((v) => v.error_m).filter((e) => e != null);
  if (frame.t_s != null && errors.length) {
    const last = view.history[view.history.length - 1];
    if (last && frame.t_s < last[0]) view.history = [];  // a replay sought backwards
    view.history.push([frame.t_s, Math.max(...errors), median(errors)]);
    if (view.history.length > 5000) view.history.splice(0, 1000);
  }
  const state = window.viewState;
  for (const v of frame.vehicles) {
    const trail = view.trails[v.sysid] || (view.trails[v.sysid] = []);
    trail.push([v.pos_m[0], v.pos_m[1]]);
    if (trail.length > TRAIL) trail.shift();
    state.vehicles[v.sysid] = v.pos_m;
    if (!(v.sysid in state.first)) state.first[v.sysid] = v.pos_m;
  }
  Object.assign(state, { status: frame.status, phase: frame.phase, t_s: frame.t_s, events: frame.events });
}

function render(frame) {
  const begin = performance.now();
  remember(frame);
  drawTop(frame);
  drawAltitude(frame);
  drawErrors(frame);
  updateTable(frame);
  updateEvents(frame);
  const now = performance.now();
  renders.push(now - begin);
  stamps.push(now);
  while (stamps.length && stamps[0] < now - 2000) stamps.shift();
  if (renders.length > 200) renders.shift();
  const s = window.viewStats;
  s.frames += 1;
  s.fps = stamps.length > 1 ? (stamps.length - 1) / ((stamps[stamps.length - 1] - stamps[0]) / 1000) : 0;
  s.render_ms_mean = renders.reduce((a, b) => a + b, 0) / renders.length;
  if (frame.wall_s != null) {  // live: the service's sampling time to drawn, on this machine's clock
    lags.push(Date.now() - frame.wall_s * 1000);
    if (lags.length > 200) lags.shift();
    const sorted = lags.slice().sort((a, b) => a - b);
    s.lag_ms_mean = lags.reduce((a, b) => a + b, 0) / lags.length;
    s.lag_ms_p95 = sorted[Math.floor(0.95 * (sorted.length - 1))];
    s.lag_ms_max = sorted[sorted.length - 1];
    // How old the newest state of the stalest vehicle was when the service sampled it.
    ages.push(1000 * Math.max(0, ...frame.vehicles.filter((v) => v.link !== "ended").map((v) => v.age_s)));
    if (ages.length > 200) ages.shift();
    s.state_age_ms_mean = ages.reduce((a, b) => a + b, 0) / ages.length;
    if (frame.sample_cpu_ms != null) costs.push(frame.sample_cpu_ms);
    if (costs.length > 200) costs.shift();
    s.sample_cpu_ms_mean = costs.length ? costs.reduce((a, b) => a + b, 0) / costs.length : null;
  }
  updateHeader(frame);
  view.drawn = true;
}

// --- live ---------------------------------------------------------------------------------------

function follow(runId) {
  document.getElementById("run").textContent = "run " + runId + " (live)";
  const scheme = location.protocol === "https:" ? "wss://" : "ws://";
  const socket = new WebSocket(scheme + location.host + withToken("/api/runs/" + encodeURIComponent(runId) + "/ws"));
  let pending = null, scheduled = false;
  socket.onmessage = (message) => {
    const data = JSON.parse(message.data);
    if (data.type === "scene") { setScene(data.scene); return; }
    if (!view.scene) return;
    pending = data;
    if (!scheduled) {  // draw the newest frame at the next paint: never a backlog
      scheduled = true;
      requestAnimationFrame(() => { scheduled = false; if (pending) render(pending); pending = null; });
    }
  };
  socket.onclose = () => { document.getElementById("run").textContent = "run " + runId + " (ended)"; };
}

// --- replay -------------------------------------------------------------------------------------

function replayFrame(doc, i) {
  const t = doc.t_s[i];
  let epoch = doc.epochs[0] || doc.scene.epochs[0];
  for (const e of doc.epochs) if (e.t_s <= t) epoch = e;  // seconds since take-off, as t
  let phase = "preflight";
  for (const [name, start] of doc.phases) if (start <= t) phase = name;
  const vehicles = [];
  for (const [sysid, v] of Object.entries(doc.vehicles)) {
    const team = epoch.team_of[sysid];
    vehicles.push({
      sysid: Number(sysid), pos_m: v.pos_m[i], yaw_rad: v.yaw_rad[i], armed: v.armed[i], mode: v.mode[i],
      link: "ok", age_s: 0, team: team == null ? null : team,
      leader: team != null && Number(epoch.leader_of_team[team]) === Number(sysid),
      error_m: v.error_m[i], flags: [], outcome: i === doc.t_s.length - 1 ? doc.outcomes[sysid] || null : null,
    });
  }
  const last = i === doc.t_s.length - 1;
  return {
    type: "frame", run: doc.run, seq: i, wall_s: null, status: last ? "replayed" : "replay", t_s: t,
    phase: last ? "done" : phase, epoch, vehicles,
    events: doc.events.filter((e) => e.t_s == null ? last : e.t_s <= t),
  };
}

async function replay(runId) {
  document.getElementById("run").textContent = "run " + runId + " (replay)";
  const answer = await fetch(withToken("/api/runs/" + encodeURIComponent(runId) + "/replay"));
  if (!answer.ok) { document.getElementById("run").textContent = "replay of " + runId + ": " + (await answer.json()).detail; return; }
  const doc = await answer.json();
  setScene(doc.scene);
  const controls = document.getElementById("controls"), seek = document.getElementById("seek");
  const play = document.getElementById("play"), speed = document.getElementById("speed");
  controls.hidden = false;
  seek.max = doc.t_s.length - 1;
  let index = 0, playing = true, clock = performance.now();
  const dt = doc.t_s.length > 1 ? doc.t_s[1] - doc.t_s[0] : 0.1;
  play.onclick = () => { playing = !playing; play.textContent = playing ? "pause" : "play"; clock = performance.now(); };
  seek.oninput = () => { index = Number(seek.value); view.trails = {}; view.history = []; render(replayFrame(doc, index)); };
  window.viewState.replay = { samples: doc.t_s.length, index: 0 };
  const tick = () => {
    const now = performance.now();
    if (playing && index < doc.t_s.length - 1) {
      index = Math.min(doc.t_s.length - 1, index + Math.max(1, Math.floor(((now - clock) / 1000) * Number(speed.value) / dt)));
      clock = now;
      seek.value = index;
      render(replayFrame(doc, index));
      window.viewState.replay.index = index;
    }
    requestAnimationFrame(tick);
  };
  render(replayFrame(doc, 0));
  requestAnimationFrame(tick);
}

// --- start --------------------------------------------------------------------------------------

async function listRuns() {
  const answer = await fetch(withToken("/api/runs"));
  const doc = await answer.json();
  if (doc.flying) { follow(doc.flying); return; }
  const box = document.getElementById("runs");
  box.hidden = false;
  box.innerHTML = "<h3>Runs</h3>";
  for (const run of doc.runs) {
    const a = document.createElement("a");
    a.href = withToken("/?replay=" + encodeURIComponent(run.id));
    a.textContent = run.id + " (" + run.status + ")";
    box.appendChild(a);
  }
}

if (params.get("run")) follow(params.get("run"));
else if (params.get("replay")) replay(params.get("replay"));
else listRuns();
