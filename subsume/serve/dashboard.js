// The dashboard's page: frames from the run over one websocket, drawn with a canvas.
// Every name and text from a robot file is set as text (textContent), never as markup.
"use strict";
(function () {
  const $ = (id) => document.getElementById(id);
  const token = new URLSearchParams(location.search).get("token") || "";
  const withToken = (p) => (token ? p + (p.includes("?") ? "&" : "?") + "token=" + encodeURIComponent(token) : p);
  const PALETTE = ["#d62728", "#ff7f0e", "#2ca02c", "#1f77b4", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22"];
  const NONE_COLOUR = "#c7c7c7";
  const SPARK_POINTS = 240;

  let setup = null;          // the run's fixed facts: arena, sensors, robot
  let hist = { t: [], winner: [], pose: [], motor: [] };
  let latest = null;         // the newest frame
  let shown = null;          // the frame on the screen (the newest, or one scrubbed to)
  let live = true;
  let colours = {};
  const sparks = {};         // sensor name -> list of readings (numbers or arrays)
  let ws = null;
  let frames = 0;

  async function api(path, body) {
    const opts = body === undefined ? {} : { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) };
    if (token) opts.headers = Object.assign(opts.headers || {}, { "X-Subsume-Token": token });
    const r = await fetch(withToken(path), opts);
    const data = await r.json().catch(() => ({ error: "not JSON" }));
    if (!r.ok) throw new Error(data.error || r.statusText);
    return data;
  }

  const text = (el, s) => { el.textContent = s === null || s === undefined ? "" : String(s); };
  const make = (tag, cls, s) => { const e = document.createElement(tag); if (cls) e.className = cls; if (s !== undefined) text(e, s); return e; };
  const colourOf = (name) => (name && colours[name]) || NONE_COLOUR;
  const fmt = (v, d) => (typeof v === "number" ? v.toFixed(d) : v === null || v === undefined ? "\u2014" : String(v));

  // ---- setup and history -------------------------------------------------------------------
  async function loadSetup() {
    setup = await api("/api/setup");
    hist = await api("/api/history");
    colours = {};
    for (const k in sparks) delete sparks[k];
    trailLayer = null;
    text($("robot"), setup.robot);
    text($("description"), setup.description || "");
    document.title = "subsume: " + setup.robot;
    if (!editorLoaded && setup.files && setup.files.length) loadEditor(setup.files[0]);
    setupCanvas();
  }

  // How the pick was made on a wired robot, in the words of `subsume explain`.
  function wiringText(arb, winner) {
    if (!arb) return "";
    const parts = [];
    if (winner && arb.at && arb.at !== winner) parts.push(`${winner}'s command enters at ${arb.at}'s place, ${arb.held ? "held by" : "through"} its suppress wire`);
    else if (arb.held) parts.push(`${winner}'s command is held by a suppress wire`);
    if (arb.committed) parts.push(`${winner} keeps control by commitment (min_hold_s)`);
    if (arb.inhibited && arb.inhibited.length) parts.push("inhibited by a wire: " + arb.inhibited.join(", "));
    return parts.join("; ");
  }

  // Each wire of the wiring with its own state and countdown: on while its `by` layer
  // proposes, then holding for hold_s (the bar and the seconds run down), then off.
  function wireTimer(w) {
    if (w.state === "on") return `on: ${w.by} proposes` + (w.hold_s ? `; holds ${fmt(w.hold_s, 2)} s after` : "");
    if (w.state === "holding") return `holding: ${fmt(w.left_s, 2)} s left of ${fmt(w.hold_s, 2)} s`;
    return "off" + (w.hold_s ? ` (holds ${fmt(w.hold_s, 2)} s)` : "");
  }

  function showWires(f) {
    const box = $("wires");
    box.replaceChildren();
    for (const w of f.wires || []) {
      const li = make("li", "wire " + w.state);
      li.dataset.kind = w.kind; li.dataset.by = w.by; li.dataset.of = w.of;
      li.appendChild(make("span", "what", `${w.kind}: ${w.by} \u2192 ${w.of}`));
      const bar = make("span", "bar"), fill = make("span", "fill");
      const share = w.state === "on" ? 1 : w.state === "holding" && w.hold_s > 0 ? w.left_s / w.hold_s : 0;
      fill.style.width = `${Math.round(Math.max(0, Math.min(1, share)) * 100)}%`;
      bar.appendChild(fill); li.appendChild(bar);
      li.appendChild(make("span", "timer", wireTimer(w)));
      box.appendChild(li);
    }
  }

  // ---- the socket --------------------------------------------------------------------------
  function connect() {
    const scheme = location.protocol === "https:" ? "wss" : "ws";
    ws = new WebSocket(`${scheme}://${location.host}${withToken("/ws")}`);
    ws.onopen = () => text($("conn"), "live");
    ws.onclose = () => { text($("conn"), "disconnected: retrying"); setTimeout(connect, 1000); };
    ws.onmessage = (m) => {
      let f;
      try { f = JSON.parse(m.data); } catch (e) { return; }
      if (f.type === "frame") onFrame(f);
    };
  }

  function send(op, value) {
    if (ws && ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify({ op: op, value: value }));
  }

  async function onFrame(f) {
    if (!setup || f.run !== setup.run) {
      await loadSetup();
    }
    frames++;
    latest = f;
    f.layers.forEach((l, i) => { if (!colours[l.name]) colours[l.name] = PALETTE[Object.keys(colours).length % PALETTE.length]; });
    const n = hist.t.length;
    if (!n || f.t > hist.t[n - 1]) {
      hist.t.push(f.t); hist.winner.push(f.winner);
      hist.pose.push(f.pose ? [f.pose[0], f.pose[1]] : null); hist.motor.push(f.motor);
      if (hist.t.length > 20000) {  // an hour at 20 frames a second: keep every other one
        for (const k of ["t", "winner", "pose", "motor"]) hist[k] = hist[k].filter((_, i) => i % 2 === 0 || i === hist[k].length - 1);
        trailLayer = null;
      }
    }
    for (const name in f.sensors) {
      const s = sparks[name] || (sparks[name] = []);
      s.push(f.sensors[name]); if (s.length > SPARK_POINTS) s.shift();
    }
    const m = sparks["\u0000motor"] || (sparks["\u0000motor"] = []);
    m.push(f.motor); if (m.length > SPARK_POINTS) m.shift();
    schedule();
  }

  // Frames come faster than a busy machine may draw them: draw the newest, once per
  // animation frame at most, and the timeline twice a second.
  let scheduled = false, timelineAt = 0;
  function schedule() {
    if (scheduled) return;
    scheduled = true;
    requestAnimationFrame(() => {
      scheduled = false;
      if (!latest) return;
      showStatus(latest);
      if (live) show(latest);
      const now = performance.now();
      if (now - timelineAt > 500) { timelineAt = now; drawTimeline(); }
    });
  }

  function showStatus(f) {
    const s = f.status;
    text($("pause"), s.paused ? "Resume" : "Pause");
    $("pause").classList.toggle("on", s.paused);
    for (const p of ["1x", "10x", "max"]) $("pace-" + p).classList.toggle("on", s.pace === p);
    for (const id of ["pause", "step", "pace-1x", "pace-10x", "pace-max"]) $(id).disabled = !s.virtual;
    const ended = s.ended ? `ended (${s.ended})` : s.paused ? "paused" : "running";
    const v = f.viewers || {};
    text($("runstate"), `run ${s.run}, seed ${s.seed}: ${ended}; ${v.count || 0} viewer(s)` + (v.bad_messages ? `, ${v.bad_messages} bad message(s) ignored` : ""));
    text($("clock"), `t = ${fmt(latest.t, 2)} s`);
  }

  // ---- one frame on the screen -------------------------------------------------------------
  function show(f) {
    shown = f;
    text($("winner"), f.winner || "nobody");
    $("winner-swatch").style.background = colourOf(f.winner);
    text($("move"), f.move);
    text($("gated"), f.gated ? "motors gated by a duty rule" : "");
    text($("t"), `t = ${fmt(f.t, 3)} s` + (live ? "" : " (scrubbed back)"));
    text($("motor"), `left ${fmt(f.motor[0], 2)}, right ${fmt(f.motor[1], 2)}`);
    const body = $("stack").tBodies[0];
    body.replaceChildren();
    for (const l of f.layers) {
      const tr = make("tr", l.role === "winner" ? "win" : l.state === "failed" ? "failed" : "");
      tr.dataset.name = l.name;
      const sw = make("span", "sw"); sw.style.background = colourOf(l.name);
      const c0 = make("td"); c0.appendChild(sw); tr.appendChild(c0);
      tr.appendChild(make("td", "name", l.name));
      tr.appendChild(make("td", "prio", l.priority));
      tr.appendChild(make("td", "state", l.role || l.state));
      tr.appendChild(make("td", "proposal", l.proposal === null ? "\u2014" : l.proposal));
      tr.appendChild(make("td", "wins", l.wins));
      body.appendChild(tr);
      const why = l.failure || l.reason;
      if (why) {
        const r = make("tr", "why"); r.dataset.name = l.name;
        const td = make("td", "reason", why); td.colSpan = 6; r.appendChild(td); body.appendChild(r);
      }
    }
    showWires(f);
    text($("wiring"), wiringText(f.arb, f.winner));
    showSensors(f);
    const ev = $("events"); ev.replaceChildren();
    for (const e of (f.events || []).slice().reverse()) {
      const data = Object.entries(e.data || {}).map(([k, v]) => `${k} ${typeof v === "object" ? JSON.stringify(v) : v}`).join(", ");
      ev.appendChild(make("li", "", `${fmt(e.t, 2)} s ${e.kind}` + (data ? ` (${data})` : "")));
    }
    drawStage(f);
  }

  function showSensors(f) {
    const box = $("sensors");
    for (const name of Object.keys(f.sensors)) {
      let row = box.querySelector(`[data-sensor="${CSS.escape(name)}"]`);
      if (!row) {
        row = make("div", "sensor"); row.dataset.sensor = name;
        row.appendChild(make("span", "name", name));
        const c = make("canvas", "spark"); c.width = 300; c.height = 40; row.appendChild(c);
        row.appendChild(make("span", "value"));
        box.appendChild(row);
      }
      const v = f.sensors[name];
      text(row.lastChild, Array.isArray(v) ? v.map((x) => fmt(x, 3)).join(" ") : fmt(v, 3));
      drawSpark(row.children[1], sparks[name] || []);
    }
    drawSpark($("spark-motor"), sparks["\u0000motor"] || [], [-1, 1]);
  }

  function drawSpark(canvas, series, range) {
    const g = canvas.getContext("2d");
    const W = canvas.width, H = canvas.height;
    g.clearRect(0, 0, W, H);
    if (!series.length) return;
    const width = Array.isArray(series[series.length - 1]) ? series[series.length - 1].length : 1;
    let lo = range ? range[0] : Infinity, hi = range ? range[1] : -Infinity;
    if (!range) for (const v of series) for (const x of (Array.isArray(v) ? v : [v])) if (typeof x === "number") { lo = Math.min(lo, x); hi = Math.max(hi, x); }
    if (!(hi > lo)) { hi = lo + 1; lo = lo - 1; }
    for (let j = 0; j < width; j++) {
      g.strokeStyle = PALETTE[(j + 3) % PALETTE.length]; g.lineWidth = 1.2; g.beginPath();
      let started = false;
      series.forEach((v, i) => {
        const x = Array.isArray(v) ? v[j] : v;
        if (typeof x !== "number") { started = false; return; }
        const px = (i / Math.max(SPARK_POINTS - 1, 1)) * W, py = H - 2 - ((x - lo) / (hi - lo)) * (H - 4);
        if (started) g.lineTo(px, py); else { g.moveTo(px, py); started = true; }
      });
      g.stroke();
    }
  }

  // ---- the arena (drawn as the replay page, `subsume view`, draws it) ----------------------
  const canvas = $("arena");
  const ctx = canvas.getContext("2d");
  let view = { s: 1, ox: 0, oy: 0, dpr: 1 };
  let arenaLayer = null;
  const px = (x) => view.ox + x * view.s;
  const py = (y) => view.oy - y * view.s;
  function circle(g, x, y, r) { g.beginPath(); g.arc(px(x), py(y), Math.max(r * view.s, 0.5), 0, 2 * Math.PI); }

  function setupCanvas() {
    const dpr = window.devicePixelRatio || 1;
    canvas.width = Math.round((canvas.clientWidth || 520) * dpr);
    canvas.height = Math.round((canvas.clientHeight || 520) * dpr);
    const A = setup && setup.arena;
    const [x0, y0, x1, y1] = A && A.size_m ? [0, 0, A.size_m[0], A.size_m[1]] : [-2, -2, 2, 2];
    const pad = 12 * dpr;
    const s = Math.min((canvas.width - 2 * pad) / (x1 - x0), (canvas.height - 2 * pad) / (y1 - y0));
    view = { s: s, dpr: dpr, ox: (canvas.width - s * (x1 - x0)) / 2 - s * x0, oy: (canvas.height - s * (y1 - y0)) / 2 + s * y1 };
    arenaLayer = document.createElement("canvas");
    arenaLayer.width = canvas.width; arenaLayer.height = canvas.height;
    drawArena(arenaLayer.getContext("2d"), A);
  }

  function drawArena(g, A) {
    g.fillStyle = "#fbfaf6"; g.fillRect(0, 0, g.canvas.width, g.canvas.height);
    if (!A) {
      g.fillStyle = "#6b7378"; g.font = `${13 * view.dpr}px sans-serif`;
      g.fillText(`no arena: the ${setup ? setup.backend : "?"} backend knows no world`, 12 * view.dpr, 22 * view.dpr);
      return;
    }
    const [w, h] = A.size_m;
    g.strokeStyle = "#ece9df"; g.lineWidth = 1;
    for (let x = 0.5; x < w; x += 0.5) { g.beginPath(); g.moveTo(px(x), py(0)); g.lineTo(px(x), py(h)); g.stroke(); }
    for (let y = 0.5; y < h; y += 0.5) { g.beginPath(); g.moveTo(px(0), py(y)); g.lineTo(px(w), py(y)); g.stroke(); }
    g.lineCap = "round";
    for (const t of A.tape || []) {
      g.strokeStyle = "#222"; g.lineWidth = Math.max((t.width_m || 0.02) * view.s, 1); g.beginPath();
      (t.points_m || []).forEach((p, i) => (i ? g.lineTo(px(p[0]), py(p[1])) : g.moveTo(px(p[0]), py(p[1]))));
      g.stroke();
    }
    g.fillStyle = "#9b9186"; g.strokeStyle = "#6e655b"; g.lineWidth = 1.5 * view.dpr;
    for (const r of A.rocks || []) {
      const [x, y] = r.position_m;
      if (r.shape === "box" && r.size_m) {
        g.save(); g.translate(px(x), py(y)); g.rotate(-(r.angle_deg || 0) * Math.PI / 180);
        const L = r.size_m[0] * view.s, W = r.size_m[1] * view.s;
        g.fillRect(-L / 2, -W / 2, L, W); g.strokeRect(-L / 2, -W / 2, L, W); g.restore();
      } else { circle(g, x, y, r.radius_m || 0.05); g.fill(); g.stroke(); }
    }
    for (const b of A.buckets || []) {
      circle(g, b.position_m[0], b.position_m[1], b.radius_m); g.fillStyle = "#7fa7cf"; g.fill();
      g.strokeStyle = "#2f5f8f"; g.lineWidth = 2 * view.dpr; g.stroke();
    }
    g.strokeStyle = "#3b3f42"; g.lineWidth = 5 * view.dpr; g.lineCap = "square";
    for (const wl of A.walls || []) { g.beginPath(); g.moveTo(px(wl.from_m[0]), py(wl.from_m[1])); g.lineTo(px(wl.to_m[0]), py(wl.to_m[1])); g.stroke(); }
    g.lineCap = "butt";
  }

  function drawLamps(g, A, lit) {
    (A.lamps || []).forEach((lamp, j) => {
      const [x, y] = lamp.position_m;
      if (j === lit) {
        const r = (A.reach_radius_m || 0.25) * view.s;
        const grad = g.createRadialGradient(px(x), py(y), 0, px(x), py(y), r * 2.2);
        grad.addColorStop(0, "rgba(255, 214, 40, 0.75)"); grad.addColorStop(1, "rgba(255, 214, 40, 0)");
        g.fillStyle = grad; g.beginPath(); g.arc(px(x), py(y), r * 2.2, 0, 2 * Math.PI); g.fill();
      }
      circle(g, x, y, lamp.base_radius_m || 0.05);
      g.fillStyle = j === lit ? "#ffd21f" : "#e4e1d8"; g.fill();
      g.strokeStyle = j === lit ? "#9b7400" : "#8f8a80"; g.lineWidth = 1.5 * view.dpr; g.stroke();
    });
  }

  function drawTrail(g, upTo) {
    g.lineWidth = 2 * view.dpr; g.lineJoin = "round"; g.lineCap = "round";
    const T = hist.t, P = hist.pose, W = hist.winner;
    let j = 0;
    while (j + 1 < T.length && T[j + 1] <= upTo + 1e-9) {
      if (!P[j] || !P[j + 1]) { j++; continue; }
      const w = W[j];
      g.strokeStyle = colourOf(w); g.beginPath(); g.moveTo(px(P[j][0]), py(P[j][1]));
      while (j + 1 < T.length && T[j + 1] <= upTo + 1e-9 && W[j] === w && P[j + 1]) { j++; g.lineTo(px(P[j][0]), py(P[j][1])); }
      g.stroke();
    }
    g.lineCap = "butt";
  }

  function drawRobot(g, f) {
    if (!f.pose) return;
    const [x, y, h] = f.pose, r = setup.body_radius_m || 0.12;
    for (const name of setup.sensor_names || []) {
      const meta = setup.sensor_meta[name] || {};
      const v = f.sensors[name];
      if (!meta.rays || !Array.isArray(v) || !meta.poses) continue;
      meta.poses.forEach((p, j) => {
        const d = v[j];
        if (typeof d !== "number") return;
        const u = h + p[2] * Math.PI / 180;
        const sx = x + p[0] * Math.cos(h) - p[1] * Math.sin(h), sy = y + p[0] * Math.sin(h) + p[1] * Math.cos(h);
        const near = meta.rays[j] ? d < meta.rays[j] * 0.9 : true;
        g.strokeStyle = near ? "rgba(214, 39, 40, 0.85)" : "rgba(214, 39, 40, 0.3)"; g.lineWidth = 1.5 * view.dpr;
        g.beginPath(); g.moveTo(px(sx), py(sy)); g.lineTo(px(sx + d * Math.cos(u)), py(sy + d * Math.sin(u))); g.stroke();
      });
    }
    circle(g, x, y, r); g.fillStyle = colourOf(f.winner); g.globalAlpha = 0.35; g.fill(); g.globalAlpha = 1;
    g.strokeStyle = "#1d2327"; g.lineWidth = 2 * view.dpr; g.stroke();
    for (const name of setup.sensor_names || []) {
      const meta = setup.sensor_meta[name] || {};
      const v = f.sensors[name];
      if (meta.marker !== "dot" || !Array.isArray(v) || !meta.poses) continue;
      meta.poses.forEach((p, j) => {
        const ex = 0.82 * (p[0] * Math.cos(h) - p[1] * Math.sin(h)), ey = 0.82 * (p[0] * Math.sin(h) + p[1] * Math.cos(h));
        const level = Math.max(0, Math.min(1, ((v[j] || 0) - 0.12) / 0.25));
        circle(g, x + ex, y + ey, r * 0.13);
        g.fillStyle = `rgb(${Math.round(120 + 135 * level)}, ${Math.round(110 + 100 * level)}, ${Math.round(60 * (1 - level))})`; g.fill();
      });
    }
    g.strokeStyle = "#1d2327"; g.lineWidth = 2.5 * view.dpr;
    g.beginPath(); g.moveTo(px(x), py(y)); g.lineTo(px(x + r * 1.25 * Math.cos(h)), py(y + r * 1.25 * Math.sin(h))); g.stroke();
  }

  // The live trail is drawn once, segment by segment, on a layer of its own; a frame
  // scrubbed back to draws its trail afresh.
  let trailLayer = null, trailDrawn = 0;
  function liveTrail() {
    if (!trailLayer) {
      trailLayer = document.createElement("canvas");
      trailLayer.width = canvas.width; trailLayer.height = canvas.height; trailDrawn = 0;
    }
    const g = trailLayer.getContext("2d");
    const P = hist.pose, W = hist.winner;
    g.lineWidth = 2 * view.dpr; g.lineCap = "round";
    for (let j = Math.max(trailDrawn - 1, 0); j + 1 < P.length; j++) {
      if (!P[j] || !P[j + 1]) continue;
      g.strokeStyle = colourOf(W[j]); g.beginPath();
      g.moveTo(px(P[j][0]), py(P[j][1])); g.lineTo(px(P[j + 1][0]), py(P[j + 1][1])); g.stroke();
    }
    trailDrawn = P.length;
    return trailLayer;
  }

  function drawStage(f) {
    if (!arenaLayer || !setup) return;
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.drawImage(arenaLayer, 0, 0);
    if (setup.arena) drawLamps(ctx, setup.arena, f.lit);
    if (f === latest) ctx.drawImage(liveTrail(), 0, 0); else drawTrail(ctx, f.t);
    drawRobot(ctx, f);
  }

  // ---- the timeline and the scrub ----------------------------------------------------------
  const tl = $("timeline");
  function drawTimeline() {
    const g = tl.getContext("2d");
    const W = tl.width, H = tl.height, T = hist.t;
    g.clearRect(0, 0, W, H);
    if (T.length < 2) return;
    const t0 = T[0], span = Math.max(T[T.length - 1] - t0, 1e-9);
    for (let i = 0; i + 1 < T.length; i++) {
      g.fillStyle = colourOf(hist.winner[i]);
      const a = ((T[i] - t0) / span) * W, b = ((T[i + 1] - t0) / span) * W;
      g.fillRect(a, 0, Math.max(b - a, 1), H - 6);
    }
    if (shown) {
      const x = ((shown.t - t0) / span) * W;
      g.fillStyle = "#1d2327"; g.fillRect(Math.min(Math.max(x - 1, 0), W - 2), 0, 2, H);
    }
  }

  async function scrubTo(fraction) {
    const T = hist.t;
    if (!T.length) return;
    live = false;
    $("live").classList.remove("on");
    const t = T[0] + fraction * (T[T.length - 1] - T[0]);
    try {
      const f = await api(`/api/at?t=${encodeURIComponent(t)}`);
      if (!live) { show(f); text($("scrubbed"), `showing ${fmt(f.t, 3)} s of ${fmt(T[T.length - 1], 1)} s`); drawTimeline(); }
    } catch (e) { text($("scrubbed"), e.message); }
  }

  function goLive() {
    live = true; $("scrub").value = $("scrub").max; $("live").classList.add("on"); text($("scrubbed"), "");
    if (latest) show(latest);
  }

  // ---- the editor --------------------------------------------------------------------------
  let editorLoaded = false, editPath = null, checkTimer = null, checkSeq = 0;
  const editor = $("editor"), gutter = $("gutter");

  async function loadEditor(path) {
    editorLoaded = true; editPath = path;
    text($("file"), path);
    const r = await api(`/api/file?path=${encodeURIComponent(path)}`);
    editor.value = r.text;
    showProblems([]);
  }

  function drawGutter(marked) {
    const n = editor.value.split("\n").length;
    const lines = [];
    for (let i = 1; i <= n; i++) lines.push((marked.has(i) ? "\u25b6 " : "") + i);
    text(gutter, lines.join("\n"));
    gutter.scrollTop = editor.scrollTop;
  }

  function showProblems(problems) {
    const list = $("problems"); list.replaceChildren();
    const marked = new Set();
    for (const p of problems) {
      const li = make("li", "problem", p.text);
      if (p.line) { marked.add(p.line); li.dataset.line = p.line; li.dataset.col = p.col; li.onclick = () => goToLine(p.line, p.col); }
      list.appendChild(li);
    }
    drawGutter(marked);
  }

  function goToLine(line, col) {
    const lines = editor.value.split("\n");
    let at = 0;
    for (let i = 0; i < line - 1 && i < lines.length; i++) at += lines[i].length + 1;
    editor.focus(); editor.setSelectionRange(at + (col || 1) - 1, at + (lines[line - 1] || "").length);
  }

  async function check() {
    const seq = ++checkSeq;
    try {
      const r = await api("/api/check", { path: editPath, text: editor.value });
      if (seq !== checkSeq) return;
      showProblems(r.problems);
      const st = $("edit-status");
      text(st, r.ok ? "valid: apply hands it to the running robot" : `${r.problems.length} problem(s)`);
      st.className = r.ok ? "ok" : "muted";
    } catch (e) { text($("edit-status"), e.message); }
  }

  async function apply() {
    checkSeq++;
    const st = $("edit-status");
    try {
      const r = await api("/api/apply", { path: editPath, text: editor.value });
      showProblems(r.problems);
      text(st, r.written ? "applied: the running robot takes it at a control iteration" : "refused: the running stack is kept");
      st.className = r.written ? "ok" : "muted";
    } catch (e) { text(st, e.message); }
  }

  async function whatIf() {
    checkSeq++;
    const st = $("edit-status"), out = $("whatif-out");
    text(st, "what if: running the robot twice up to now\u2026"); st.className = "muted";
    try {
      const seconds = Math.max(1, Number($("whatif-s").value) || 60);
      const r = await api("/api/whatif", { path: editPath, text: editor.value, seconds: seconds });
      showProblems(r.problems || []);
      if (!r.ok) { text(st, "what if: fix the file first"); text(out, ""); return; }
      const replayed = r.replayed && r.replayed.length ? `; the run's own hot reload${r.replayed.length > 1 ? "s" : ""} replayed at ${r.replayed.map((t) => fmt(t, 2) + " s").join(", ")}` : "";
      const what = `what if: ${r.window}, as it ran and with the edited file from ${fmt(r.from_s, 1)} s${replayed}`;
      text(st, what);
      text(out, what + "\n\n" + r.text);
    } catch (e) { text(st, "what if: " + e.message); }
  }

  // ---- wiring up ---------------------------------------------------------------------------
  $("pause").onclick = () => send(latest && latest.status.paused ? "resume" : "pause");
  $("step").onclick = () => send("step");
  for (const p of ["1x", "10x", "max"]) $("pace-" + p).onclick = () => send("pace", p);
  $("restart").onclick = () => send("restart", Math.max(0, Math.floor(Number($("seed").value) || 0)));
  $("scrub").oninput = () => scrubTo(Number($("scrub").value) / Number($("scrub").max));
  $("live").onclick = goLive;
  tl.onclick = (e) => { const r = tl.getBoundingClientRect(); const f = (e.clientX - r.left) / r.width; $("scrub").value = Math.round(f * 1000); scrubTo(f); };
  editor.oninput = () => { drawGutter(new Set()); clearTimeout(checkTimer); checkTimer = setTimeout(check, 250); };
  editor.onscroll = () => { gutter.scrollTop = editor.scrollTop; };
  $("apply").onclick = apply;
  $("whatif").onclick = whatIf;
  window.subsumeDashboard = { frames: () => frames, latest: () => latest, shown: () => shown, hist: () => hist, check: check, scrubTo: scrubTo, goLive: goLive };
  $("live").classList.add("on");
  loadSetup().then(connect).catch((e) => text($("conn"), "cannot reach the run: " + e.message));
})();
