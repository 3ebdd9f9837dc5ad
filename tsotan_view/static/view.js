// tsotan view: draws frames of a mission (live over a WebSocket, or a replay with a slider).
// Plain browser JavaScript and SVG: no build step, nothing loaded from outside this server.
"use strict";

const SVG = "http://www.w3.org/2000/svg";
const $ = (id) => document.getElementById(id);

const state = {
  info: null,
  history: [],          // [{t, J, omega}] in time order
  frame: null,
  colours: new Map(),   // robot id -> colour
  robotNodes: new Map(),
  planNodes: new Map(),
  taskNodes: new Map(),
  chainNodes: new Map(),  // task id -> polyline through its errands (tasks of several errands)
  replay: null,         // {frames} in replay mode
  tasks: new Map(),     // live: task id -> task, merged from frames that carry only the changed tasks
  changed: new Set(),   // live: ids of the tasks changed since the last frame drawn
  robotsKey: "",        // the robots' ids as last drawn (task colours follow a robot's place in the list)
};

function svg(tag, attrs, parent) {
  const node = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs || {})) node.setAttribute(k, v);
  if (parent) parent.appendChild(node);
  return node;
}

// Distinct colours by the robot's place in the (naturally sorted) list: golden-angle hues, the very
// colours of `tsotan render` (tsotan_dist/render.py, robot_colours).
function colourOf(id, index) {
  if (!state.colours.has(id)) {
    const hue = ((index * 137.508) % 360).toFixed(3);
    state.colours.set(id, `hsl(${hue}, 70%, 42%)`);
  }
  return state.colours.get(id);
}

// -- the map, drawn once ------------------------------------------------------------------
function drawMap(info) {
  const map = $("map");
  map.setAttribute("viewBox", `0 0 ${info.width} ${info.height}`);
  const floor = $("floor");
  floor.setAttribute("width", info.width);
  floor.setAttribute("height", info.height);
  const runs = { "@": [], "O": [], "T": [], "S": [], "W": [] };
  info.rows.forEach((row, y) => {
    let x = 0;
    while (x < row.length) {
      const letter = row[x];
      let end = x + 1;
      while (end < row.length && row[end] === letter) end++;
      if (letter in runs) runs[letter].push(`M${x} ${y}h${end - x}v1h${x - end}z`);
      x = end;
    }
  });
  $("obstacles").setAttribute("d", runs["@"].concat(runs["O"], runs["T"]).join(""));
  $("swamp").setAttribute("d", runs["S"].join(""));
  $("water").setAttribute("d", runs["W"].join(""));
  $("mission").textContent = info.mission;
  $("mode").textContent = info.mode;
  $("gamma-label").textContent = `γ·Ω (γ = ${info.gamma})`;
  document.title = `tsotan view: ${info.mission}`;
}

// -- one frame ------------------------------------------------------------------------------
function keep(nodes, ids, remove) {
  for (const [id, node] of nodes) {
    if (!ids.has(id)) { remove(node); nodes.delete(id); }
  }
}

function drawRobots(frame) {
  const layer = $("robots"), plans = $("plans");
  const ids = new Set();
  frame.robots.forEach((robot, index) => {
    ids.add(robot.id);
    const colour = colourOf(robot.id, index);
    let node = state.robotNodes.get(robot.id);
    if (!node) {
      const g = svg("g", { class: "robot", "data-id": robot.id }, layer);
      svg("title", {}, g);
      const disc = svg("circle", { class: "robot-disc", fill: colour }, g);
      const label = svg("text", {}, g);
      label.textContent = robot.id.replace(/^r(?=\d)/, "");
      const cross = svg("path", { class: "cross", d: "M-0.35 -0.35L0.35 0.35M-0.35 0.35L0.35 -0.35" }, g);
      node = { g, disc, label, cross };
      state.robotNodes.set(robot.id, node);
    }
    const cell = robot.cell;
    // A robot that neither moved nor changed state is left as it is (most of a large fleet, most frames).
    const key = `${cell}|${robot.state}|${robot.radius}`;
    if (node.key !== key) {
      node.key = key;
      node.g.style.display = cell ? "" : "none";
      if (cell) node.g.setAttribute("transform", `translate(${cell[0] + 0.5} ${cell[1] + 0.5})`);
      node.g.setAttribute("data-state", robot.state);
      node.g.firstChild.textContent = `${robot.id}: ${robot.state}` + (cell ? ` at [${cell[0]}, ${cell[1]}]` : "");
      node.disc.setAttribute("r", robot.radius);
      node.disc.setAttribute("class", `robot-disc ${robot.state}`);
      node.cross.style.display = robot.state === "failed" ? "" : "none";
      node.label.style.display = robot.radius >= 0.25 ? "" : "none";
    }

    let plan = state.planNodes.get(robot.id);
    if (!plan) {
      plan = svg("polyline", { class: "plan", stroke: colour, "data-id": robot.id }, plans);
      state.planNodes.set(robot.id, plan);
    }
    const points = robot.plan.map((c) => `${c[0] + 0.5},${c[1] + 0.5}`).join(" ");
    if (plan.getAttribute("points") !== points) plan.setAttribute("points", points);
  });
  keep(state.robotNodes, ids, (n) => n.g.remove());
  keep(state.planNodes, ids, (n) => n.remove());
  const counts = { moving: 0, parked: 0, deadlocked: 0, failed: 0 };
  frame.robots.forEach((r) => { counts[r.state] = (counts[r.state] || 0) + 1; });
  $("robot-count").textContent = frame.robots.length;
  $("robot-states").textContent = Object.entries(counts).map(([k, v]) => `${k} ${v}`).join(" · ");
}

// Only the tasks in `changed` (ids) are redrawn; null: every task (a replay frame, the first live frame,
// or the robots' list changed, which moves the colours).
function drawTasks(frame, changed) {
  const layer = $("tasks");
  const indexOf = new Map(frame.robots.map((r, i) => [r.id, i]));
  const robotsKey = frame.robots.map((r) => r.id).join(" ");
  if (robotsKey !== state.robotsKey) { state.robotsKey = robotsKey; changed = null; }
  const counts = { pending: 0, assigned: 0, done: 0, rejected: 0, cancelled: 0 };
  for (const task of frame.tasks) counts[task.state] += 1;
  const byId = changed === null ? null : new Map(frame.tasks.map((t) => [t.id, t]));
  const drawn = changed === null ? frame.tasks : [...changed].map((id) => byId.get(id)).filter((t) => t);
  const ids = new Set(changed === null ? frame.tasks.map((t) => t.id) : []);
  const chains = new Set();
  for (const task of drawn) {
    let node = state.taskNodes.get(task.id);
    if (!node) {
      node = svg("rect", { width: 0.5, height: 0.5, "data-id": task.id }, layer);
      svg("title", {}, node);
      state.taskNodes.set(task.id, node);
    }
    // A task of several errands: the square on the next errand to reach (the last once done), its chain drawn.
    const errands = task.errands || [task.cell];
    const at = errands[Math.min(task.reached || 0, errands.length - 1)];
    node.setAttribute("x", at[0] + 0.25);
    node.setAttribute("y", at[1] + 0.25);
    node.setAttribute("class", `task ${task.state}`);
    node.setAttribute("data-state", task.state);
    const colour = task.robot !== null && indexOf.has(task.robot) ? colourOf(task.robot, indexOf.get(task.robot)) : null;
    if (task.errands && task.state !== "done" && task.state !== "rejected") {
      let chain = state.chainNodes.get(task.id);
      if (!chain) {
        chain = svg("polyline", { class: "chain", "data-id": task.id }, $("chains"));
        state.chainNodes.set(task.id, chain);
      }
      chain.setAttribute("points", task.errands.slice(task.reached).map((c) => `${c[0] + 0.5},${c[1] + 0.5}`).join(" "));
      chain.setAttribute("stroke", colour || "#666");
      chains.add(task.id);
    } else if (changed !== null && state.chainNodes.has(task.id)) {
      state.chainNodes.get(task.id).remove();
      state.chainNodes.delete(task.id);
    }
    node.setAttribute("fill", task.state === "assigned" && colour ? colour : "none");
    node.setAttribute("stroke", colour && task.state !== "pending" ? colour : "#666");
    node.firstChild.textContent = `${task.id}: ${task.state}` + (task.robot ? ` (${task.robot})` : "");
  }
  if (changed === null) {
    keep(state.taskNodes, ids, (n) => n.remove());
    keep(state.chainNodes, chains, (n) => n.remove());
  }
  $("tasks-done").textContent = counts.done;
  $("tasks-pending").textContent = counts.pending;
  $("tasks-assigned").textContent = counts.assigned;
}

function drawOccupied(frame) {
  const layer = $("occupied");
  const key = frame.occupied.map((c) => c.join(",")).join(";");
  if (layer.getAttribute("data-key") === key) return;
  layer.setAttribute("data-key", key);
  layer.replaceChildren();
  for (const [x, y] of frame.occupied) svg("rect", { x, y, width: 1, height: 1, class: "occupied-cell" }, layer);
}

// -- the chart: J, Ω and γ·Ω as step lines up to the frame's timestep --------------------------
function stepPath(points, value, scaleX, scaleY, tEnd) {
  let d = "", last = null;
  for (const p of points) {
    const y = value(p);
    if (y === null || y === undefined) { last = null; continue; }
    d += last === null ? `M${scaleX(p.t)} ${scaleY(y)}` : `H${scaleX(p.t)}V${scaleY(y)}`;
    last = p;
  }
  if (last !== null && tEnd > last.t) d += `H${scaleX(tEnd)}`;
  return d;
}

function drawChart(tNow) {
  const gamma = state.info ? state.info.gamma : 1;
  const points = state.history.filter((p) => p.t <= tNow);
  const W = 320, H = 200, left = 34, right = 8, top = 8, bottom = 22;
  const tMax = Math.max(10, tNow, ...points.map((p) => p.t));
  const yMax = Math.max(10, ...points.map((p) => Math.max(p.J || 0, (p.omega || 0) * gamma)));
  const scaleX = (t) => (left + (t / tMax) * (W - left - right)).toFixed(1);
  const scaleY = (v) => (H - bottom - (v / yMax) * (H - top - bottom)).toFixed(1);
  const axes = $("chart-axes");
  axes.replaceChildren();
  svg("path", { class: "axis", d: `M${left} ${top}V${H - bottom}H${W - right}` }, axes);
  for (const [x, y, text, anchor] of [[left - 4, top + 8, Math.round(yMax), "end"], [left - 4, H - bottom, 0, "end"],
    [W - right, H - 6, `t = ${tMax}`, "end"], [left, H - 6, 0, "start"]]) {
    svg("text", { x, y, class: "axis-label", "text-anchor": anchor }, axes).textContent = text;
  }
  $("chart-j").setAttribute("d", stepPath(points, (p) => p.J, scaleX, scaleY, tNow));
  $("chart-omega").setAttribute("d", stepPath(points, (p) => p.omega, scaleX, scaleY, tNow));
  $("chart-gamma-omega").setAttribute("d",
    stepPath(points, (p) => (p.omega === null ? null : p.omega * gamma), scaleX, scaleY, tNow));
  $("chart").setAttribute("data-points", points.length);
  state.chartScale = { left, right, W, tMax, points };
}

// Values on hover: the last point at or before the timestep under the mouse.
$("chart").addEventListener("mousemove", (event) => {
  const scale = state.chartScale;
  if (!scale) return;
  const box = $("chart").getBoundingClientRect();
  const x = ((event.clientX - box.left) / box.width) * scale.W;
  const t = Math.round(((x - scale.left) / (scale.W - scale.left - scale.right)) * scale.tMax);
  const point = scale.points.filter((p) => p.t <= t).pop();
  const gamma = state.info ? state.info.gamma : 1;
  const shown = (v) => (v === null || v === undefined ? "–" : Number(v).toFixed(1));
  $("chart-value").textContent = point
    ? `t = ${point.t}: J = ${shown(point.J)}, Ω = ${shown(point.omega)}, γ·Ω = ${shown(point.omega === null ? null : point.omega * gamma)}`
    : "";
});

// `changed`: the ids of the tasks changed since the frame drawn before (null: draw every task).
function show(frame, changed = null) {
  performance.mark("show-start");
  state.frame = frame;
  $("timestep").textContent = frame.t;
  drawOccupied(frame);
  drawTasks(frame, changed);
  drawRobots(frame);
  drawChart(frame.t);
  const over = $("over");
  over.hidden = !frame.over;
  over.textContent = frame.over ? `finished: ${frame.over}` : "";
  if (window.tsotanConsole) window.tsotanConsole.frame(frame, changed);
  performance.measure("show", "show-start");   // read by scripts/bench_page.py
}

function takeInfo(info) {
  if (info && (!state.info || state.info.mission !== info.mission || state.info.rows !== info.rows)) {
    state.info = info;
    window.tsotanInfo = info;   // the console reads the map's size
    drawMap(info);
  }
}

// -- live: a WebSocket that reconnects ------------------------------------------------------------
function follow() {
  const socket = new WebSocket(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`);
  $("connection").textContent = "connecting";
  socket.onopen = () => { $("connection").textContent = "live"; };
  socket.onmessage = (event) => {
    const message = JSON.parse(event.data);
    if (message.info) takeInfo(message.info);
    if (message.history) {
      state.history.length = Math.min(state.history.length, message.history_from || 0);
      state.history.push(...message.history);
    }
    if (message.frame) {
      // Every frame's tasks are merged at once (a frame may carry only the changed ones); only the
      // newest frame is drawn, once per animation frame: a page slower than the mission skips frames
      // instead of falling behind it.
      const frame = message.frame;
      if (!frame.tasks_partial) { state.tasks = new Map(); state.changed = null; }
      for (const task of frame.tasks) {
        state.tasks.set(task.id, task);
        if (state.changed !== null) state.changed.add(task.id);
      }
      const drawing = state.latest !== undefined && state.latest !== null;
      state.latest = frame;
      if (!drawing) {
        requestAnimationFrame(() => {
          const latest = state.latest, changed = state.changed;
          state.latest = null;
          state.changed = new Set();
          show({ ...latest, tasks: [...state.tasks.values()] }, changed);
        });
      }
    }
  };
  socket.onclose = () => {
    if (state.frame && state.frame.over) {
      // The page outlives the mission: it keeps the mission's last state and its tables.
      $("connection").textContent = "mission over: its last state";
      return;
    }
    $("connection").textContent = "disconnected: retrying";
    setTimeout(follow, 1000);
  };
}

// -- replay: a slider over the frames -----------------------------------------------------------------
function replay(document_) {
  state.replay = document_;
  state.history = document_.history;
  const slider = $("slider"), play = $("play");
  $("replay").hidden = false;
  $("connection").textContent = `${document_.frames.length} timesteps`;
  slider.max = Math.max(0, document_.frames.length - 1);
  const showAt = (t) => { slider.value = t; show(document_.frames[t]); };
  slider.oninput = () => showAt(Number(slider.value));
  const step = (by) => showAt(Math.min(Number(slider.max), Math.max(0, Number(slider.value) + by)));
  $("step-back").onclick = () => step(-1);
  $("step-on").onclick = () => step(1);
  let timer = null;
  const stop = () => { clearInterval(timer); timer = null; play.textContent = "▶"; };
  play.onclick = () => {
    if (timer) return stop();
    if (Number(slider.value) >= Number(slider.max)) showAt(0);
    play.textContent = "❚❚";
    timer = setInterval(() => {
      const next = Number(slider.value) + 1;
      if (next > Number(slider.max)) return stop();
      showAt(next);
    }, 1000 / Number($("speed").value));
  };
  $("speed").onchange = () => { if (timer) { stop(); play.onclick(); } };
  const at = Number(new URLSearchParams(location.search).get("t")) || 0;   // ?t= links
  showAt(Math.min(Number(slider.max), Math.max(0, at)));
}

async function start() {
  const response = await fetch("/api/state");
  const initial = await response.json();
  takeInfo(initial.info);
  if (initial.frames) return replay(initial);
  state.history = initial.history || [];
  if (initial.frame) {
    for (const task of initial.frame.tasks) state.tasks.set(task.id, task);
    show(initial.frame);
  }
  follow();
}

start();
