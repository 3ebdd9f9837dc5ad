// tsotan view, the console: task and robot tables, events, coordinates on hover, submit and cancel.
// Writing goes through the view's HTTP API (/api/tasks) and needs the write token (docs/view.md).
"use strict";

(() => {
  const $ = (id) => document.getElementById(id);
  const TABLE_EVERY_MS = 250;   // tables are redrawn at most 4 times a second
  const ALL_ROWS_UP_TO = 100;   // a longer table is virtualised: only the rows in sight (and a margin) exist
  const ROW_PX = 20;            // every row's height (view.css), so that spacers stand for the rows not drawn
  const MARGIN_ROWS = 15;
  const consoleState = { canWrite: false, frame: null, due: false, sort: { task: "id", robot: "id" },
                         selected: null, lastRender: 0, renderMs: [], tasksChanged: true, taskList: [], chain: [] };
  const collator = new Intl.Collator(undefined, { numeric: true });

  function cellOf(event) {
    const map = $("map");
    const point = map.createSVGPoint();
    point.x = event.clientX; point.y = event.clientY;
    const local = point.matrixTransform(map.getScreenCTM().inverse());
    return [Math.floor(local.x), Math.floor(local.y)];
  }

  function inMap(cell) {
    const rows = window.tsotanInfo ? window.tsotanInfo.rows : null;
    return cell[0] >= 0 && cell[1] >= 0 && (!rows || (cell[1] < rows.length && cell[0] < rows[0].length));
  }

  $("map").addEventListener("mousemove", (event) => {
    const cell = cellOf(event);
    $("hover-cell").textContent = inMap(cell) ? `${cell[0]}, ${cell[1]}` : "–";
  });
  // Zoom (wheel, around the mouse) and pan (drag) for large maps; a double click shows the whole map.
  const view = { box: null, drag: null, dragged: false };
  const whole = () => [0, 0, window.tsotanInfo.width, window.tsotanInfo.height];
  const setBox = (box) => { view.box = box; $("map").setAttribute("viewBox", box.join(" ")); };
  $("map").addEventListener("wheel", (event) => {
    if (!window.tsotanInfo) return;
    event.preventDefault();
    const box = view.box || whole();
    const map = $("map"), point = map.createSVGPoint();
    point.x = event.clientX; point.y = event.clientY;
    const at = point.matrixTransform(map.getScreenCTM().inverse());
    const factor = event.deltaY > 0 ? 1.25 : 0.8;
    const width = Math.min(whole()[2], Math.max(4, box[2] * factor));
    const height = width * (box[3] / box[2]);
    setBox([at.x - (at.x - box[0]) * (width / box[2]), at.y - (at.y - box[1]) * (height / box[3]), width, height]);
  }, { passive: false });
  $("map").addEventListener("mousedown", (event) => {
    view.drag = [event.clientX, event.clientY, view.box || (window.tsotanInfo ? whole() : null)];
    view.dragged = false;
  });
  window.addEventListener("mouseup", () => { view.drag = null; });
  $("map").addEventListener("mousemove", (event) => {
    if (!view.drag || !view.drag[2] || !(event.buttons & 1)) return;
    const [x0, y0, box] = view.drag;
    if (Math.abs(event.clientX - x0) + Math.abs(event.clientY - y0) < 5 && !view.dragged) return;
    view.dragged = true;
    const scale = box[2] / $("map").getBoundingClientRect().width;
    setBox([box[0] - (event.clientX - x0) * scale, box[1] - (event.clientY - y0) * scale, box[2], box[3]]);
  });
  $("map").addEventListener("dblclick", () => { if (window.tsotanInfo) setBox(whole()); });

  $("map").addEventListener("click", (event) => {
    if (view.dragged) { view.dragged = false; return; }   // the end of a pan, not a pick
    const cell = cellOf(event);
    if (!inMap(cell)) return;
    if ($("submit-chain-mode").checked) {
      consoleState.chain.push(cell);
      showChain();
      if (consoleState.chain.length > 1) return;   // x and y stay the first errand
    }
    $("submit-x").value = cell[0];
    $("submit-y").value = cell[1];
  });

  // An errand chain, built by clicking cells: shown as "[x, y] → [x, y] …".
  function showChain() {
    const chain = consoleState.chain;
    $("submit-chain").textContent = chain.length ? chain.map((c) => `[${c[0]}, ${c[1]}]`).join(" → ") : "none";
  }
  $("submit-chain-clear").onclick = () => { consoleState.chain = []; showChain(); };
  $("submit-chain-mode").onchange = () => { consoleState.chain = []; showChain(); };

  async function call(method, path, body) {
    const response = await fetch(path, { method, headers: { "Content-Type": "application/json" },
                                         body: body === undefined ? undefined : JSON.stringify(body) });
    let answer = {};
    try { answer = await response.json(); } catch (error) { answer = { error: response.statusText }; }
    return [response.status, answer];
  }

  $("submit-form").addEventListener("submit", async (event) => {
    event.preventDefault();
    const chained = $("submit-chain-mode").checked && consoleState.chain.length > 0;
    const task = chained ? { errands: consoleState.chain.slice() }
      : { x: Number($("submit-x").value), y: Number($("submit-y").value) };
    if ($("submit-id").value) task.id = $("submit-id").value;
    const [status, reply] = await call("POST", "/api/tasks", task);
    const result = $("submit-result");
    result.dataset.status = reply.status || "error";
    const where = reply.errands ? reply.errands.map((c) => `[${c}]`).join(" → ") : `[${reply.cell}]`;
    result.textContent = reply.status === "accepted" ? `accepted: ${reply.id} at ${where}`
      : `${reply.status || "error " + status}: ${reply.reason || reply.error}`;
    if (chained && reply.status === "accepted") { consoleState.chain = []; showChain(); }
  });

  async function cancel(taskId) {
    const [status, reply] = await call("DELETE", `/api/tasks/${encodeURIComponent(taskId)}`);
    const result = $("submit-result");
    result.dataset.status = reply.status || "error";
    result.textContent = `cancel ${taskId}: ${reply.status || "error " + status} (${reply.reason || reply.error})`;
  }

  function cellText(cell) { return cell ? `${cell[0]}, ${cell[1]}` : ""; }

  function sorted(rows, key) {
    const value = (row) => (Array.isArray(row[key]) ? row[key].join(",") : String(row[key] ?? ""));
    return rows.map((row) => [value(row), row]).sort((a, b) => collator.compare(a[0], b[0])).map((pair) => pair[1]);
  }

  // The rows of `list` into `table`'s body: all of them for a short list; for a long one only those in
  // sight of its scrolling box, between two spacer rows as tall as the rows left out.
  function fill(table, list, makeRow) {
    const body = table.tBodies[0];
    if (list.length <= ALL_ROWS_UP_TO) {
      body.replaceChildren(...list.map(makeRow));
      return;
    }
    const box = table.parentElement;
    // Where the body's first row would be, in the box's scrolled content.
    const top = table.tHead.getBoundingClientRect().bottom - box.getBoundingClientRect().top + box.scrollTop;
    const first = Math.max(0, Math.floor((box.scrollTop - top) / ROW_PX) - MARGIN_ROWS);
    const last = Math.min(list.length, first + Math.ceil(box.clientHeight / ROW_PX) + 2 * MARGIN_ROWS);
    const spacer = (rows) => {
      const row = document.createElement("tr");
      row.className = "spacer";
      row.style.height = `${rows * ROW_PX}px`;
      return row;
    };
    body.replaceChildren(spacer(first), ...list.slice(first, last).map(makeRow), spacer(list.length - last));
  }

  function select(kind, id) {
    consoleState.selected = { kind, id };
    document.querySelectorAll(".selected").forEach((node) => node.classList.remove("selected"));
    let robot = kind === "robot" ? id : null;
    if (kind === "task") {
      const task = (consoleState.frame.tasks || []).find((t) => t.id === id);
      document.querySelector(`#tasks [data-id="${CSS.escape(id)}"]`)?.classList.add("selected");
      robot = task ? task.robot : null;
    }
    if (robot) {
      document.querySelector(`#robots g.robot[data-id="${CSS.escape(robot)}"]`)?.classList.add("selected");
      document.querySelector(`#plans [data-id="${CSS.escape(robot)}"]`)?.classList.add("selected");
    }
    render(true);
  }

  function taskRow(task) {
    const row = document.createElement("tr");
    row.dataset.id = task.id;
    row.dataset.state = task.state;
    for (const text of [task.id, cellText(task.cell), task.state, task.robot ?? "", task.released_at ?? "",
      task.ended_at ?? "", task.reason ?? ""]) {
      row.insertCell().textContent = text;
    }
    const last = row.insertCell();
    if (task.state === "pending" || task.state === "assigned") {
      const button = document.createElement("button");
      button.type = "button";
      button.className = "cancel";
      button.textContent = "cancel";
      button.disabled = !consoleState.canWrite;
      button.onclick = (event) => { event.stopPropagation(); cancel(task.id); };
      last.appendChild(button);
    }
    row.onclick = () => select("task", task.id);
    if (consoleState.selected && consoleState.selected.id === task.id) row.classList.add("selected");
    return row;
  }

  function robotRow(robot, tasksOf) {
    const row = document.createElement("tr");
    row.dataset.id = robot.id;
    row.dataset.state = robot.state;
    for (const text of [robot.id, robot.state, cellText(robot.cell), (tasksOf.get(robot.id) || []).join(" ")]) {
      row.insertCell().textContent = text;
    }
    row.onclick = () => select("robot", robot.id);
    const chosen = consoleState.selected;
    if (chosen && chosen.kind === "robot" && chosen.id === robot.id) row.classList.add("selected");
    return row;
  }

  function render(now) {
    const frame = consoleState.frame;
    if (!frame) return;
    const since = performance.now() - consoleState.lastRender;
    if (!now && since < TABLE_EVERY_MS) {
      if (!consoleState.due) { consoleState.due = true; setTimeout(() => { consoleState.due = false; render(true); },
        TABLE_EVERY_MS - since); }
      return;
    }
    const began = performance.now();
    consoleState.lastRender = began;
    const filter = $("task-filter").value;
    if (consoleState.tasksChanged) {   // sorted again only when a task changed (or the order or filter did)
      consoleState.taskList = sorted(frame.tasks.filter((t) => !filter || t.state === filter), consoleState.sort.task);
      consoleState.tasksChanged = false;
    }
    const tasks = consoleState.taskList;
    fill($("task-table"), tasks, taskRow);
    $("task-count").textContent = `${tasks.length} shown`;
    const tasksOf = new Map();
    for (const task of frame.tasks) {
      if (task.state === "assigned" && task.robot) tasksOf.set(task.robot, [...(tasksOf.get(task.robot) || []), task.id]);
    }
    const robots = sorted(frame.robots, consoleState.sort.robot);
    fill($("robot-table"), robots, (r) => robotRow(r, tasksOf));
    // The timestep the tables show: up to TABLE_EVERY_MS behind the map's (read by the browser tests).
    $("task-table").dataset.t = $("robot-table").dataset.t = frame.t;
    const spent = performance.now() - began;
    consoleState.renderMs.push(spent);
    document.body.dataset.renderMs = spent.toFixed(2);   // read by the browser test (render time per update)
  }

  for (const [table, kind] of [["task-table", "task"], ["robot-table", "robot"]]) {
    $(table).tHead.addEventListener("click", (event) => {
      const key = event.target.dataset.key;
      if (key) { consoleState.sort[kind] = key; consoleState.tasksChanged = true; render(true); }
    });
    $(table).parentElement.addEventListener("scroll", () => render(true), { passive: true });
  }
  $("task-filter").onchange = () => { consoleState.tasksChanged = true; render(true); };

  function addEvent(event) {
    const item = document.createElement("li");
    item.dataset.type = event.type;
    const what = event.task ? ` ${event.task}` : event.robot ? ` ${event.robot}` : "";
    const detail = event.reason || event.text || "";
    item.textContent = `t=${event.t} ${event.type.replace(/_/g, " ")}${what}${detail ? ": " + detail : ""}`;
    $("events").prepend(item);
    while ($("events").children.length > 200) $("events").lastChild.remove();
  }

  async function start() {
    const [status, mission] = await call("GET", "/api/mission");
    if (status !== 200) return;   // a replay: no API, nothing to write
    consoleState.canWrite = Boolean(mission.can_write);
    $("submit-button").disabled = !consoleState.canWrite;
    $("access-note").textContent = consoleState.canWrite
      ? "Console: this page may submit and cancel tasks (the submitter's rights, no more)."
      : "Read-only: this page changes nothing in the mission.";
    const events = new EventSource("/api/events");
    events.onmessage = (message) => addEvent(JSON.parse(message.data));
    events.onerror = () => { if (consoleState.frame && consoleState.frame.over) events.close(); };
    render(true);
  }

  window.tsotanConsole = {
    frame(frame, changed) {
      consoleState.frame = frame;
      if (changed === null || changed === undefined || changed.size > 0) consoleState.tasksChanged = true;
      render(false);
    },
    state: consoleState,
  };
  start();
})();
