// usarteam operator console: one websocket (/ws), the views, keyboard and gamepad controls.
// No build step. The protocol is in docs/console.md; the server validates every message.
(() => {
  "use strict";

  const CELL = { UNKNOWN: 0, OPEN: 1, CLIMBABLE: 2, NON_CLIMBABLE: 3, VICTIM: 4 };
  const COLORS = ["#2b2f36", "#d8d2c0", "#c9953c", "#5a3b2c", "#e5534b"];
  const DEAD_ZONE = 0.35; // gamepad stick dead zone (fraction of full deflection)
  const PAD = { A: 0, B: 1, X: 2, Y: 3, LB: 4, RB: 5, LT: 6, RT: 7, BACK: 8, START: 9,
                UP: 12, DOWN: 13, LEFT: 14, RIGHT: 15 };
  const KEY_DRIVE = { w: "forward", arrowup: "forward", s: "backward", arrowdown: "backward",
                      a: "rotate_left", arrowleft: "rotate_left", d: "rotate_right",
                      arrowright: "rotate_right" };
  const SPEEDS = [0.5, 1, 2, 4, 8];

  const S = {
    mission: null, state: null, map: null, trails: [], selected: 0, role: "none",
    ws: null, nextId: 1, waiting: new Map(), camTimes: [], camFrames: 0, confirmEnd: false,
    held: { key: null, pad: null }, driveAckSeq: -1, lastSeq: -1, padPrev: [], padName: "",
    errors: [], connected: false,
    // Hooks for a page built on the console (the study mode): listeners get every server
    // message; while suspended, keys and gamepad go to that page, not to the robots.
    listeners: [], suspended: false, send: null,
  };
  window.usarConsole = S; // read by the end-to-end tests and handy in the browser's devtools

  const $ = (id) => document.getElementById(id);
  let token = sessionStorage.getItem("usarteam-token");
  if (!token) {
    const a = new Uint8Array(12);
    crypto.getRandomValues(a);
    token = Array.from(a, (x) => x.toString(16).padStart(2, "0")).join("");
    sessionStorage.setItem("usarteam-token", token);
  }

  // ------------------------------------------------------------------ connection

  function connect() {
    const ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws");
    S.ws = ws;
    ws.onopen = () => { send("hello", { token }); };
    ws.onmessage = (ev) => { onMessage(JSON.parse(ev.data)); };
    ws.onclose = () => {
      S.connected = false;
      S.role = "none";
      for (const w of S.waiting.values()) w({ type: "error", message: "connection lost" });
      S.waiting.clear();
      setConn("reconnecting", "off");
      setTimeout(connect, 1000);
    };
  }

  function send(type, fields = {}) {
    const ws = S.ws;
    if (!ws || ws.readyState !== WebSocket.OPEN) {
      toast("not connected to the server");
      return Promise.resolve({ type: "error", message: "not connected" });
    }
    const id = S.nextId++;
    ws.send(JSON.stringify({ type, id, ...fields }));
    return new Promise((resolve) => S.waiting.set(id, resolve));
  }

  function onMessage(msg) {
    switch (msg.type) {
      case "mission": onMission(msg); break;
      case "map": onMap(msg); break;
      case "trails": onTrails(msg); break;
      case "state": onState(msg); break;
      case "camera": onCamera(msg); break;
      case "ack": onReply(msg); break;
      case "error": onReply(msg); toast(msg.message); S.errors.push(msg.message); break;
      default: break;
    }
    for (const listener of S.listeners) listener(msg);
  }

  function onReply(msg) {
    if (msg.type === "ack" && msg.about === "hello") {
      S.role = msg.role;
      S.connected = true;
      setConn(S.role === "operator" ? "operator" : "observing", S.role === "operator" ? "on" : "observer");
      send("select", { robot: S.selected });
    }
    if (msg.type === "ack" && msg.about === "claim") {
      S.role = "operator";
      setConn("operator", "on");
    }
    if (msg.about === "drive") S.driveAckSeq = S.lastSeq;
    const w = msg.id != null ? S.waiting.get(msg.id) : undefined;
    if (w) { S.waiting.delete(msg.id); w(msg); }
  }

  function setConn(text, cls) {
    const el = $("conn");
    el.textContent = text;
    el.className = "conn " + cls;
    if (cls === "observer") {
      el.title = "another tab is the operator; this one observes";
    }
  }

  let toastTimer = 0;
  function toast(text, info = false) {
    const el = $("toast");
    el.textContent = text;
    el.className = "show" + (info ? " info" : "");
    clearTimeout(toastTimer);
    toastTimer = setTimeout(() => { el.className = ""; }, 3500);
  }

  // ------------------------------------------------------------------ messages

  function onMission(msg) {
    const fresh = !S.mission || S.mission.mission !== msg.mission;
    S.mission = msg;
    if (fresh) {
      S.trails = Array.from({ length: msg.robots }, () => []);
      S.map = null;
      S.state = null;
      if (S.selected >= msg.robots) S.selected = 0;
    }
    $("mode-badge").textContent = msg.mode === "teleop" ? "TELEOP" : "SEMI-AUTO";
    $("mode-badge").className = "badge " + msg.mode;
    $("mission-label").textContent = (msg.label ? msg.label + " - " : "") +
      `${msg.scenario}, ${msg.robots} robots`;
    buildLegend();
    send("select", { robot: S.selected });
  }

  function onMap(msg) {
    const bin = atob(msg.cells);
    const cells = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) cells[i] = bin.charCodeAt(i);
    const layer = document.createElement("canvas");
    layer.width = msg.cols;
    layer.height = msg.rows;
    const ctx = layer.getContext("2d");
    const img = ctx.createImageData(msg.cols, msg.rows);
    const rgb = COLORS.map(hexRgb);
    for (let i = 0; i < cells.length; i++) {
      const c = rgb[cells[i]] || rgb[0];
      img.data[4 * i] = c[0]; img.data[4 * i + 1] = c[1]; img.data[4 * i + 2] = c[2];
      img.data[4 * i + 3] = 255;
    }
    ctx.putImageData(img, 0, 0);
    S.map = { rows: msg.rows, cols: msg.cols, cells, layer, version: msg.version };
    drawMap();
  }

  function onTrails(msg) {
    if (!S.mission || msg.mission !== S.mission.mission) return;
    msg.points.forEach((pts, i) => {
      const t = S.trails[i] || (S.trails[i] = []);
      t.length = Math.min(t.length, msg.start[i]);
      for (const p of pts) t.push(p);
    });
  }

  function onCamera(msg) {
    if (msg.robot !== S.selected) return;
    $("camera").src = "data:image/jpeg;base64," + msg.jpeg;
    S.camFrames++;
    const now = performance.now();
    S.camTimes.push(now);
    while (S.camTimes.length && now - S.camTimes[0] > 2000) S.camTimes.shift();
    const span = (now - S.camTimes[0]) / 1000;
    const fps = S.camTimes.length > 1 && span > 0 ? (S.camTimes.length - 1) / span : 0;
    $("cam-fps").textContent = `${fps.toFixed(1)} frames/s, t=${fmtClock(msg.time_s)}`;
  }

  function onState(msg) {
    if (S.mission && msg.mission !== S.mission.mission) return;
    S.state = msg;
    S.lastSeq = msg.seq;
    const c = msg.clock;
    $("clock").textContent = fmtClock(c.time_s);
    $("btn-pause").textContent = !c.started ? "Start" : c.paused ? "Resume" : "Pause";
    const sp = $("speed");
    if (document.activeElement !== sp) sp.value = String(c.speed);
    const m = msg.metrics;
    $("m-coverage").textContent = m.coverage_pct.toFixed(1);
    $("m-tagged").textContent = m.victims_tagged;
    $("m-collisions").textContent = m.collisions;
    $("m-ie").textContent = m.interaction_effort.toFixed(3);
    renderTeam();
    renderAlerts();
    renderRobot();
    drawMap();
    renderOverlay();
    pumpDrive();
  }

  // ------------------------------------------------------------------ views

  function fmtClock(t) {
    const s = Math.floor(t);
    const h = Math.floor(s / 3600), mm = Math.floor((s % 3600) / 60), ss = s % 60;
    return (h ? h + ":" + String(mm).padStart(2, "0") : mm) + ":" + String(ss).padStart(2, "0");
  }

  function hexRgb(h) {
    return [1, 3, 5].map((i) => parseInt(h.slice(i, i + 2), 16));
  }

  function robotColor(i) { return `hsl(${(i * 137.508) % 360}, 70%, 55%)`; }

  function buildLegend() {
    const tele = S.mission && S.mission.mode === "teleop";
    const items = tele
      ? [["unknown", COLORS[0]], ["visited", COLORS[1]], ["victim (tagged)", COLORS[4]]]
      : [["unknown", COLORS[0]], ["open", COLORS[1]], ["climbable", COLORS[2]],
         ["non-climbable", COLORS[3]], ["victim", COLORS[4]]];
    const el = $("legend");
    el.innerHTML = "";
    for (const [name, col] of items) {
      el.insertAdjacentHTML("beforeend", `<span><i style="background:${col}"></i>${name}</span>`);
    }
    el.insertAdjacentHTML("beforeend",
      '<span><i style="border:2px dashed #8b949e;background:none"></i>sub-scene</span>' +
      '<span>&#9679;&#8594; robot (ID, heading)</span><span>&#10006; tag</span>' +
      '<span style="color:#58a6ff">blue ring: MAN</span><span style="color:#f85149">red ring: asks for help</span>');
    $("map-note").textContent = tele ? "teleop: visited cells and victims only" : "merged team map";
  }

  let geom = null;
  function drawMap() {
    const cv = $("map");
    const wrap = $("map-wrap");
    const dpr = window.devicePixelRatio || 1;
    const W = wrap.clientWidth, H = wrap.clientHeight;
    if (cv.width !== Math.round(W * dpr) || cv.height !== Math.round(H * dpr)) {
      cv.width = Math.round(W * dpr); cv.height = Math.round(H * dpr);
    }
    const ctx = cv.getContext("2d");
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.fillStyle = "#111418";
    ctx.fillRect(0, 0, W, H);
    const mi = S.mission;
    if (!mi) return;
    const k = Math.max(1, Math.min(W / mi.cols, H / mi.rows));
    const ox = (W - k * mi.cols) / 2, oy = (H - k * mi.rows) / 2;
    geom = { k, ox, oy };
    const X = (c) => ox + (c + 0.5) * k, Y = (r) => oy + (r + 0.5) * k;
    if (S.map) {
      ctx.imageSmoothingEnabled = false;
      ctx.drawImage(S.map.layer, ox, oy, k * mi.cols, k * mi.rows);
    }
    ctx.setLineDash([4, 3]);
    ctx.strokeStyle = "#8b949e";
    ctx.lineWidth = 1;
    ctx.font = `${Math.max(9, Math.min(12, k * 1.6))}px sans-serif`;
    for (const s of mi.subscenes) {
      ctx.strokeRect(ox + s.col0 * k, oy + s.row0 * k, (s.col1 - s.col0) * k, (s.row1 - s.row0) * k);
      ctx.fillStyle = "#8b949e";
      ctx.fillText("S" + s.index, ox + s.col0 * k + 2, oy + s.row0 * k + 11);
    }
    ctx.setLineDash([]);
    S.trails.forEach((t, i) => {
      if (t.length < 2) return;
      ctx.strokeStyle = robotColor(i);
      ctx.globalAlpha = 0.55;
      ctx.lineWidth = Math.max(1, k * 0.18);
      ctx.beginPath();
      ctx.moveTo(X(t[0][1]), Y(t[0][0]));
      for (let j = 1; j < t.length; j++) ctx.lineTo(X(t[j][1]), Y(t[j][0]));
      ctx.stroke();
      ctx.globalAlpha = 1;
    });
    const st = S.state;
    if (!st) return;
    for (const [r, c] of st.tags) { // a white X with a dark edge: visible on the victim's red
      const x = X(c), y = Y(r), d = Math.max(3, k * 0.6);
      for (const [col, w] of [["#0d1014", Math.max(3, k * 0.35)], ["#ffffff", Math.max(1.5, k * 0.16)]]) {
        ctx.strokeStyle = col;
        ctx.lineWidth = w;
        ctx.beginPath();
        ctx.moveTo(x - d, y - d); ctx.lineTo(x + d, y + d);
        ctx.moveTo(x + d, y - d); ctx.lineTo(x - d, y + d);
        ctx.stroke();
      }
    }
    const blink = Math.floor(performance.now() / 400) % 2 === 0;
    for (const rb of st.robots) {
      const x = X(rb.col), y = Y(rb.row), rad = Math.max(4, k * 0.45);
      const a = rb.heading * Math.PI / 4;
      ctx.fillStyle = robotColor(rb.id);
      ctx.beginPath(); ctx.arc(x, y, rad, 0, 2 * Math.PI); ctx.fill();
      ctx.strokeStyle = "#0d1014"; ctx.lineWidth = 1; ctx.stroke();
      ctx.strokeStyle = "#ffffff"; ctx.lineWidth = Math.max(1.5, k * 0.15);
      ctx.beginPath(); ctx.moveTo(x, y);
      ctx.lineTo(x + Math.cos(a) * rad * 1.9, y - Math.sin(a) * rad * 1.9); ctx.stroke();
      if (rb.mode === "MAN") {
        ctx.strokeStyle = "#58a6ff"; ctx.lineWidth = 2;
        ctx.beginPath(); ctx.arc(x, y, rad + 2.5, 0, 2 * Math.PI); ctx.stroke();
      }
      if (rb.help && blink) {
        ctx.strokeStyle = "#f85149"; ctx.lineWidth = 2.5;
        ctx.beginPath(); ctx.arc(x, y, rad + 5, 0, 2 * Math.PI); ctx.stroke();
      }
      if (rb.id === S.selected) {
        ctx.strokeStyle = "#ffffff"; ctx.lineWidth = 1.5; ctx.setLineDash([2, 2]);
        ctx.beginPath(); ctx.arc(x, y, rad + 8, 0, 2 * Math.PI); ctx.stroke();
        ctx.setLineDash([]);
      }
      ctx.fillStyle = "#ffffff";
      ctx.font = `bold ${Math.max(10, Math.min(13, k * 1.2))}px sans-serif`;
      ctx.fillText(String(rb.id), x + rad + 2, y - rad);
    }
  }

  // The team view and the alerts are updated in place (rows are rebuilt only when the team or
  // the set of alerts changes), so a click is never lost to a re-render.
  function renderTeam() {
    const st = S.state;
    const body = $("team").tBodies[0];
    if (body.rows.length !== st.robots.length) {
      body.innerHTML = st.robots.map((r) =>
        `<tr data-robot="${r.id}"><td><span style="color:${robotColor(r.id)}">&#9679;</span> R${r.id}</td>` +
        "<td></td><td></td><td></td><td></td></tr>").join("");
    }
    st.robots.forEach((r, i) => {
      const tr = body.rows[i];
      tr.className = `${r.id === S.selected ? "selected" : ""} ${r.help ? "help" : ""}`;
      const c = tr.cells;
      setText(c[1], r.mode + (st.active_robot === r.id ? " *" : ""));
      c[1].className = "mode-" + r.mode;
      setText(c[2], r.subtask);
      setText(c[3], r.help ? "HELP" : "");
      setText(c[4], `${r.idle_s.toFixed(0)} s`);
    });
  }

  function setText(el, text) { if (el.textContent !== text) el.textContent = text; }

  function renderAlerts() {
    const st = S.state;
    const el = $("alerts");
    setText($("alert-count"), st.alerts.length ? `${st.alerts.length} open` : "");
    const key = st.alerts.map((a) => a.id).join(",") || (st.supervised ? "none" : "teleop");
    if (el.dataset.key !== key) {
      el.dataset.key = key;
      if (!st.alerts.length) {
        el.innerHTML = `<li class="none">${st.supervised ? "no robot needs help" : "teleoperation: no help requests"}</li>`;
      } else {
        el.innerHTML = st.alerts.map((a, i) => {
          const what = a.reason === "stuck" ? "stuck" :
            `victim? (confidence ${a.confidence != null ? a.confidence.toFixed(2) : "-"})`;
          return `<li class="${i === 0 ? "newest" : ""}" data-robot="${a.robot}" data-alert="${a.id}">` +
            `<span><b>R${a.robot}</b> ${what} <small>${a.level}-level, <span class="age"></span></small></span>` +
            `<button data-jump="${a.robot}">Go</button></li>`;
        }).join("");
      }
    }
    st.alerts.forEach((a, i) => {
      const age = el.children[i] && el.children[i].querySelector(".age");
      if (age) setText(age, `${a.age_s.toFixed(0)} s ago`);
    });
  }

  function renderRobot() {
    const st = S.state;
    const r = st.robots[S.selected];
    if (!r) return;
    $("cam-robot").textContent = "R" + r.id;
    const who = st.active_robot === r.id ? "under your control" : r.mode === "MAN" ? "MAN" : "AUTO";
    $("robot-status").textContent =
      `R${r.id}: ${who} - ${r.subtask} - cell (${r.row}, ${r.col}), heading ${r.heading * 45} deg` +
      (r.queued ? `, ${r.queued} queued` : "");
    const serving = st.serving.filter((q) => q.robot === r.id);
    const open = st.alerts.filter((q) => q.robot === r.id);
    const reqs = serving.concat(open);
    $("serving").textContent = reqs.map((q) => q.reason === "stuck"
      ? "asks for help: stuck - drive it out, then hand back (B)"
      : `asks: is there a victim at (${q.cell[0]}, ${q.cell[1]})? confirm C / reject R`).join("; ");
  }

  function renderOverlay() {
    const st = S.state;
    const ov = $("overlay"), box = $("overlay-box");
    if (S.confirmEnd) {
      ov.className = "";
      box.innerHTML = "<h3>End the mission now?</h3><p>Enter / gamepad A: end it. Esc / gamepad B: go on.</p>" +
        '<button id="end-yes" class="danger">End mission</button> <button id="end-no">Go on</button>';
      return;
    }
    if (st && st.done) {
      ov.className = "";
      const r = st.result || {};
      const rows = [["ended by", st.ended_by], ["coverage", `${r.coverage_pct} %`],
        ["victims found", `${r.victims_found_pct} % of ${r.victims_total}`], ["false tags", r.false_tags],
        ["collisions", r.collisions], ["exploration time", `${r.exploration_time_s} s`],
        ["operator control time", `${r.operator_control_time_s} s`], ["interaction effort", r.interaction_effort]];
      box.innerHTML = "<h3>Mission over</h3><table>" +
        rows.map(([a, b]) => `<tr><td>${a}</td><td><b>${escapeHtml(String(b))}</b></td></tr>`).join("") +
        "</table>" + (S.role === "operator" ? '<p><button id="new-mission">New mission (next seed)</button></p>' : "");
      return;
    }
    if (st && !st.clock.started) {
      ov.className = "";
      const mi = S.mission;
      box.innerHTML = `<h3>${mi ? escapeHtml(mi.label || "Mission") : "Mission"} ready</h3>` +
        `<p>${mi ? `${mi.robots} robots, ${mi.mode === "teleop" ? "teleoperation: you drive every robot" : "semi-autonomous: serve the robots' help requests"}` : ""}</p>` +
        (S.role === "operator" ? '<p>Press <b>Space</b> or gamepad <b>Start</b> to begin.</p><button id="start">Start mission</button>'
          : "<p>Waiting for the operator to start.</p>" + (st.operator_connected ? "" : '<button id="claim">Take the operator seat</button>'));
      return;
    }
    ov.className = "hidden";
  }

  function escapeHtml(s) {
    return s.replace(/[&<>"]/g, (ch) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" })[ch]);
  }

  // ------------------------------------------------------------------ commands

  function select(robot) {
    if (!S.mission) return;
    const n = S.mission.robots;
    S.selected = ((robot % n) + n) % n;
    S.camTimes = [];
    send("select", { robot: S.selected });
    if (S.state) { renderTeam(); renderRobot(); drawMap(); }
  }

  function selectRel(d) { select(S.selected + d); }

  function jumpToHelp() {
    const st = S.state;
    if (!st || !st.alerts.length) { toast("no robot asks for help", true); return; }
    // Oldest first (first come, first served); skip the robot already selected.
    const byAge = st.alerts.slice().sort((a, b) => a.time_s - b.time_s);
    const next = byAge.find((a) => a.robot !== S.selected) || byAge[0];
    select(next.robot);
  }

  async function ensureControl() {
    const st = S.state;
    if (!st) return false;
    if (st.active_robot === S.selected) return true;
    const rep = await send("take_control", { robot: S.selected });
    return rep.type === "ack";
  }

  async function driveNow(action) {
    if (!(await ensureControl())) return;
    send("drive", { robot: S.selected, action });
  }

  // Held inputs repeat once the robot's queue is empty in a state newer than the last drive.
  function pumpDrive() {
    const action = S.held.key || S.held.pad;
    const st = S.state;
    if (!action || !st || st.active_robot !== S.selected) return;
    const r = st.robots[S.selected];
    if (r && r.queued === 0 && st.seq > S.driveAckSeq && S.driveAckSeq >= 0) {
      S.driveAckSeq = Number.MAX_SAFE_INTEGER; // until this drive is acknowledged
      send("drive", { robot: S.selected, action });
    }
  }

  async function tag() {
    if (!(await ensureControl())) return;
    send("tag", { robot: S.selected });
  }

  async function verdict(isVictim) {
    if (!(await ensureControl())) return;
    const rep = await send("resolve_victim", { robot: S.selected, is_victim: isVictim });
    if (rep.type === "ack" && isVictim && rep.cell) send("tag", { robot: S.selected, cell: rep.cell });
  }

  function handBack() { send("hand_back", { robot: S.selected }); }

  function togglePause() {
    const st = S.state;
    if (!st || st.done) return;
    send(st.clock.started && !st.clock.paused ? "pause" : "resume");
  }

  function changeSpeed(d) {
    const st = S.state;
    if (!st) return;
    let i = SPEEDS.findIndex((s) => s >= st.clock.speed - 1e-9);
    if (i < 0) i = SPEEDS.length - 1;
    const j = Math.max(0, Math.min(SPEEDS.length - 1, i + d));
    send("set_speed", { speed: SPEEDS[j] });
  }

  function askEnd() {
    if (S.state && S.state.done) return;
    S.confirmEnd = true;
    renderOverlay();
  }

  function answerEnd(yes) {
    S.confirmEnd = false;
    if (yes) send("end_mission");
    renderOverlay();
  }

  const COMMANDS = {
    take_control: () => ensureControl(), hand_back: handBack, tag, confirm: () => verdict(true),
    reject: () => verdict(false),
  };

  // ------------------------------------------------------------------ keyboard

  document.addEventListener("keydown", (e) => {
    if (S.suspended) return;
    if (e.target && (e.target.tagName === "SELECT" || e.target.tagName === "INPUT")) return;
    const k = e.key.toLowerCase();
    if (S.confirmEnd) {
      if (k === "enter" || k === "y") answerEnd(true);
      else if (k === "escape" || k === "n") answerEnd(false);
      e.preventDefault();
      return;
    }
    if (k === "tab") { e.preventDefault(); selectRel(e.shiftKey ? -1 : 1); return; }
    const drive = KEY_DRIVE[k];
    if (drive) {
      e.preventDefault();
      if (e.repeat) return;
      S.held.key = drive;
      driveNow(drive);
      return;
    }
    if (e.repeat) return;
    if (e.shiftKey && k === "e") { askEnd(); e.preventDefault(); return; }
    switch (k) {
      case " ": togglePause(); break;
      case "t": ensureControl(); break;
      case "b": handBack(); break;
      case "g": tag(); break;
      case "c": verdict(true); break;
      case "r": verdict(false); break;
      case "h": jumpToHelp(); break;
      case "+": case "=": changeSpeed(1); break;
      case "-": changeSpeed(-1); break;
      default: return;
    }
    e.preventDefault();
  });

  document.addEventListener("keyup", (e) => {
    const drive = KEY_DRIVE[e.key.toLowerCase()];
    if (drive && S.held.key === drive) S.held.key = null;
  });
  window.addEventListener("blur", () => { S.held.key = null; });

  // ------------------------------------------------------------------ gamepad (standard mapping)

  function pollPad() {
    const pads = navigator.getGamepads ? navigator.getGamepads() : [];
    let pad = null;
    for (const p of pads || []) if (p && p.connected !== false) { pad = p; break; }
    if (!pad) {
      if (S.padName) { S.padName = ""; $("pad-status").textContent = "no gamepad"; }
      S.held.pad = null;
      return;
    }
    if (S.padName !== pad.id) { S.padName = pad.id; $("pad-status").textContent = "gamepad: " + pad.id; }
    if (S.suspended) { S.held.pad = null; S.padPrev = pad.buttons.map((b) => !!b && (b.pressed || b.value > 0.5)); return; }
    const down = (i) => { const b = pad.buttons[i]; return !!b && (b.pressed || b.value > 0.5); };
    const prev = S.padPrev;
    const hit = (i) => down(i) && !prev[i];
    if (S.confirmEnd) {
      if (hit(PAD.A)) answerEnd(true);
      else if (hit(PAD.B)) answerEnd(false);
    } else {
      if (hit(PAD.A)) ensureControl();
      if (hit(PAD.B)) handBack();
      if (hit(PAD.X)) tag();
      if (hit(PAD.Y)) verdict(true);
      if (hit(PAD.LT)) verdict(false);
      if (hit(PAD.LB)) selectRel(-1);
      if (hit(PAD.RB)) selectRel(1);
      if (hit(PAD.RT)) jumpToHelp();
      if (hit(PAD.BACK)) askEnd();
      if (hit(PAD.START)) togglePause();
    }
    const ax = pad.axes[0] || 0, ay = pad.axes[1] || 0;
    const stick = Math.hypot(ax, ay) >= DEAD_ZONE;
    let act = null;
    if (down(PAD.UP)) act = "forward";
    else if (down(PAD.DOWN)) act = "backward";
    else if (down(PAD.LEFT)) act = "rotate_left";
    else if (down(PAD.RIGHT)) act = "rotate_right";
    else if (stick && Math.abs(ay) >= Math.abs(ax)) act = ay < 0 ? "forward" : "backward";
    else if (stick) act = ax < 0 ? "rotate_left" : "rotate_right";
    if (S.confirmEnd) act = null;
    if (act !== S.held.pad) {
      S.held.pad = act;
      if (act) driveNow(act);
    }
    S.padPrev = pad.buttons.map((b, i) => down(i));
  }
  setInterval(pollPad, 30);

  // ------------------------------------------------------------------ mouse

  document.addEventListener("click", (e) => {
    const t = e.target;
    if (!(t instanceof Element)) return;
    const button = t.closest("button");
    if (button) button.blur(); // keys go to the console, never to a focused button
    const jump = t.closest("[data-jump]");
    if (jump) { select(Number(jump.dataset.jump)); return; }
    const row = t.closest("tr[data-robot], li[data-robot]");
    if (row) { select(Number(row.dataset.robot)); return; }
    const cmd = t.closest("[data-cmd]");
    if (cmd) { COMMANDS[cmd.dataset.cmd](); return; }
    const dr = t.closest("[data-drive]");
    if (dr) { driveNow(dr.dataset.drive); return; }
    if (t.id === "btn-pause" || t.id === "start") togglePause();
    else if (t.id === "btn-end") askEnd();
    else if (t.id === "end-yes") answerEnd(true);
    else if (t.id === "end-no") answerEnd(false);
    else if (t.id === "new-mission") send("new_mission");
    else if (t.id === "claim") send("claim");
  });

  $("map").addEventListener("click", (e) => {
    if (!geom || !S.state) return;
    const rect = e.currentTarget.getBoundingClientRect();
    const col = (e.clientX - rect.left - geom.ox) / geom.k - 0.5;
    const row = (e.clientY - rect.top - geom.oy) / geom.k - 0.5;
    let best = null, bd = 2.5;
    for (const r of S.state.robots) {
      const d = Math.hypot(r.row - row, r.col - col);
      if (d < bd) { bd = d; best = r.id; }
    }
    if (best !== null) select(best);
  });

  $("speed").addEventListener("change", (e) => { send("set_speed", { speed: Number(e.target.value) }); e.target.blur(); });
  window.addEventListener("resize", drawMap);
  setInterval(() => { if (S.state) drawMap(); }, 400); // blink the help rings

  S.send = send;
  connect();
})();
