// railstep monitor: draws the /ws frames on an SVG top view, sends commands over REST.
// Geometry comes computed from the server (services/api/monitor/scene.py) in world metres;
// this file maps it to the screen and turns clicks and keys into POST /target and /stop.
"use strict";
(() => {
  const SVGNS = "http://www.w3.org/2000/svg";
  const $ = (id) => document.getElementById(id);
  const map = $("map");
  const world = $("world");
  const RECONNECT_MS = 1000;
  const LOCAL_TARGET_MS = 300; // how long our own last target beats a frame that lags it
  const DRAG_MIN_PX = 6; // a shorter drag is a click: the yaw is kept
  const REPEAT_MS = 100; // a held key nudges 10 times a second, within the api's rate limit
  const ARROW_TOKENS = { ArrowUp: "UP", ArrowDown: "DOWN", ArrowLeft: "LEFT", ArrowRight: "RIGHT" };

  // px per m; the centre is in world metres.
  const view = { cx: 0, cy: 0, scale: 400, follow: true, placed: false };
  const monitor = {
    config: null,
    frame: null,
    framesReceived: 0,
    rateHz: 0,
    connected: false,
    stepLevel: 2,
    localTarget: null, // {x, y, theta, t, at}: the last target we sent, as accepted
    sent: [], // every command answered: {path, status, body}
    view,
    dragging: null,
    worldToClient(x, y) {
      const point = map.createSVGPoint();
      point.x = x;
      point.y = y;
      const p = point.matrixTransform(world.getScreenCTM());
      return { x: p.x, y: p.y };
    },
    clientToWorld(x, y) {
      const point = map.createSVGPoint();
      point.x = x;
      point.y = y;
      const p = point.matrixTransform(world.getScreenCTM().inverse());
      return { x: p.x, y: p.y };
    },
  };
  window.railstepMonitor = monitor;
  const frameTimes = [];

  // -- helpers -------------------------------------------------------------------------
  const fmt = (v, digits = 3) => (v >= 0 ? "+" : "") + v.toFixed(digits);
  const deg = (rad) => (rad * 180) / Math.PI;
  const wrap = (a) => {
    const w = a - 2 * Math.PI * Math.floor((a + Math.PI) / (2 * Math.PI));
    return w <= -Math.PI ? Math.PI : w;
  };
  const poseText = (x, y, theta) =>
    `x ${fmt(x)} m  y ${fmt(y)} m\nθ ${fmt(theta)} rad (${fmt(deg(theta), 1)}°)`;
  const pointsOf = (poly) => (poly ? poly.map((p) => `${p[0]},${p[1]}`).join(" ") : "");

  function setPolygon(el, poly) {
    el.setAttribute("points", pointsOf(poly));
    el.classList.toggle("hidden", !poly || poly.length === 0);
  }

  function setPose(el, pose) {
    el.classList.toggle("hidden", !pose);
    if (!pose) return;
    el.setAttribute("transform", `translate(${pose[0]},${pose[1]}) rotate(${deg(pose[2])})`);
    el.dataset.x = pose[0];
    el.dataset.y = pose[1];
    el.dataset.yaw = pose[2];
  }

  function children(group, count, tag) {
    while (group.childElementCount > count) group.lastChild.remove();
    const make = group instanceof SVGElement ? () => document.createElementNS(SVGNS, tag) : () => document.createElement(tag);
    while (group.childElementCount < count) group.appendChild(make());
    return Array.from(group.children);
  }

  // -- view ----------------------------------------------------------------------------
  function applyView() {
    const w = Math.max(1, map.clientWidth) / view.scale;
    const h = Math.max(1, map.clientHeight) / view.scale;
    map.setAttribute("viewBox", `${view.cx - w / 2} ${-view.cy - h / 2} ${w} ${h}`);
    drawGrid(w, h);
  }

  function drawGrid(w, h) {
    const spacing = view.scale > 250 ? 0.1 : view.scale > 60 ? 0.5 : 2;
    const x0 = Math.floor((view.cx - w / 2) / spacing) * spacing;
    const y0 = Math.floor((view.cy - h / 2) / spacing) * spacing;
    const lines = [];
    for (let x = x0; x <= view.cx + w / 2; x += spacing) lines.push([x, y0 - spacing, x, view.cy + h / 2 + spacing]);
    for (let y = y0; y <= view.cy + h / 2; y += spacing) lines.push([x0 - spacing, y, view.cx + w / 2 + spacing, y]);
    const els = children($("grid"), lines.length, "line");
    lines.forEach(([xa, ya, xb, yb], k) => {
      const el = els[k];
      el.setAttribute("x1", xa);
      el.setAttribute("y1", ya);
      el.setAttribute("x2", xb);
      el.setAttribute("y2", yb);
      el.classList.toggle("axis", Math.abs(xa - xb) < 1e-9 ? Math.abs(xa) < 1e-9 : Math.abs(ya) < 1e-9);
    });
  }

  // Re-centre only when the robot nears the edge: a view that moves every frame would move
  // the map under the operator's pointer while aiming a target.
  function follow(base) {
    if (!view.follow || !base || monitor.dragging) return;
    const w = map.clientWidth / view.scale;
    const h = map.clientHeight / view.scale;
    if (!view.placed || Math.abs(base[0] - view.cx) > 0.3 * w || Math.abs(base[1] - view.cy) > 0.3 * h) {
      view.cx = base[0];
      view.cy = base[1];
      view.placed = true;
      applyView();
    }
  }

  function zoom(factor) {
    view.scale = Math.min(2000, Math.max(10, view.scale * factor));
    applyView();
  }

  // -- drawing -------------------------------------------------------------------------
  function drawLabels(scene) {
    const size = 12 / view.scale;
    const labels = [];
    for (const step of scene.planned) labels.push([step.pose[0], step.pose[1], String(step.i)]);
    if (scene.target) labels.push([scene.target[0] + 0.04, scene.target[1] + 0.04, "target"]);
    const els = children($("labels"), labels.length, "text");
    labels.forEach(([x, y, text], k) => {
      els[k].setAttribute("x", x);
      els[k].setAttribute("y", -y); // the labels group is not flipped: text stays upright
      els[k].setAttribute("font-size", size);
      els[k].textContent = text;
    });
  }

  function draw(scene) {
    const feet = scene.feet;
    for (const side of ["left", "right"]) {
      const el = $(`foot-${side}`);
      setPolygon(el, feet ? feet[side] : null);
      const pose = feet ? feet[`${side}_pose`] : null;
      if (pose) {
        el.dataset.x = pose[0];
        el.dataset.y = pose[1];
        el.dataset.yaw = pose[2];
      }
      const stance = scene.target_stance;
      setPolygon($(`target-stance-${side}`), stance ? stance[side] : null);
    }
    setPose($("base-marker"), scene.base);
    setPose($("target-marker"), scene.target);
    $("base-path").setAttribute("points", pointsOf(scene.base_path));
    $("com-path").setAttribute("points", pointsOf(scene.com_path));
    setPolygon($("landing-area"), scene.landing_area ? scene.landing_area.polygon : null);

    const planned = children($("planned"), scene.planned.length, "g");
    scene.planned.forEach((step, k) => {
      const group = planned[k];
      group.setAttribute("class", `planned ${step.swing}${step.feasible ? "" : " infeasible"}`);
      group.dataset.i = step.i;
      const [poly] = children(group, 1, "polygon");
      poly.setAttribute("points", pointsOf(step.polygon));
    });

    const rail = scene.rail;
    $("rail").classList.toggle("hidden", !rail);
    if (rail) {
      const line = $("rail-line");
      line.setAttribute("x1", rail.start[0]);
      line.setAttribute("y1", rail.start[1]);
      line.setAttribute("x2", rail.goal[0]);
      line.setAttribute("y2", rail.goal[1]);
      const feetEls = children($("rail-feet"), rail.feet.length, "polygon");
      rail.feet.forEach((f, k) => feetEls[k].setAttribute("points", pointsOf(f.polygon)));
      const mark = $("rail-landing");
      mark.classList.toggle("hidden", !rail.landing_com);
      if (rail.landing_com) {
        mark.setAttribute("cx", rail.landing_com[0]);
        mark.setAttribute("cy", rail.landing_com[1]);
      }
    }
    drawLabels(scene);
  }

  function panel(frame) {
    const state = frame.state;
    $("mode").textContent = state.mode;
    $("mode").className = state.mode;
    $("step").textContent = state.step === null ? "-" : String(state.step);
    const t = state.target;
    $("target").textContent = t ? `${poseText(t.x, t.y, t.theta)}\nfrom ${t.source}` : "none";
    if (state.base) {
      let text = poseText(state.base[0], state.base[1], state.base[5]);
      const stale = monitor.config ? monitor.config.stale_state_s : 0.5;
      if (state.state_age_s !== null && state.state_age_s > stale) text += `\nSTALE ${state.state_age_s.toFixed(1)} s`;
      $("measured").textContent = text;
    } else {
      $("measured").textContent = "no robot state yet";
    }
    const services = children($("services"), Object.keys(state.services).length, "li");
    Object.entries(state.services).forEach(([name, up], k) => {
      services[k].textContent = name;
      services[k].className = up ? "up" : "down";
    });
    const logs = children($("logs"), frame.logs.length, "li");
    frame.logs.forEach((record, k) => {
      const el = logs[frame.logs.length - 1 - k]; // newest first
      el.textContent = `${record.service} ${record.level}: ${record.msg}`;
      el.className = record.level;
    });
    $("rate").textContent = `${monitor.rateHz.toFixed(0)} /s`;
  }

  function stepSizeText() {
    const c = monitor.config;
    if (!c) return "-";
    const lin = monitor.stepLevel * c.linear_step_increment_m;
    const ang = monitor.stepLevel * c.angular_step_increment_rad;
    return `${lin.toFixed(2)} m / ${ang.toFixed(1)} rad`;
  }

  // -- stream --------------------------------------------------------------------------
  function onFrame(frame) {
    monitor.frame = frame;
    monitor.framesReceived += 1;
    const now = performance.now();
    frameTimes.push(now);
    while (frameTimes.length && frameTimes[0] < now - 1000) frameTimes.shift();
    monitor.rateHz = frameTimes.length;
    follow(frame.scene.base);
    draw(frame.scene);
    if (monitor.show3d) monitor.draw3d(frame);
    panel(frame);
  }

  function connect() {
    const scheme = location.protocol === "https:" ? "wss" : "ws";
    const socket = new WebSocket(`${scheme}://${location.host}/ws`);
    socket.onopen = () => {
      monitor.connected = true;
      $("connection").textContent = "live";
      $("connection").className = "good";
    };
    socket.onmessage = (event) => {
      const message = JSON.parse(event.data);
      if (message.type === "hello") {
        if (!monitor.config) monitor.stepLevel = message.config.default_step_level;
        monitor.config = message.config;
        $("step-size").textContent = stepSizeText();
      } else if (message.type === "frame") {
        onFrame(message);
      }
    };
    socket.onclose = () => {
      monitor.connected = false;
      $("connection").textContent = "disconnected: retrying";
      $("connection").className = "bad";
      setTimeout(connect, RECONNECT_MS);
    };
  }

  // -- commands (REST, like every other client) ----------------------------------------
  let queue = Promise.resolve(); // one command at a time: a nudge starts from the previous

  function notice(text) {
    $("notice").textContent = text;
  }

  async function post(path, body) {
    const headers = {};
    if (body !== undefined) headers["content-type"] = "application/json";
    const token = $("token").value.trim();
    if (token) headers.authorization = `Bearer ${token}`;
    let response;
    try {
      response = await fetch(path, {
        method: "POST",
        headers,
        body: body === undefined ? undefined : JSON.stringify(body),
      });
    } catch (error) {
      notice(`${path}: ${error}`);
      return null;
    }
    let answer = null;
    try {
      answer = await response.json();
    } catch (_error) {
      answer = null;
    }
    monitor.sent.push({ path, status: response.status, body: answer });
    if (response.status === 202) return answer;
    const detail = answer && (answer.message || answer.detail);
    const why = response.status === 401 ? "a token is needed (keys and token, below)" : detail;
    notice(`${path} refused (${response.status}): ${typeof why === "string" ? why : JSON.stringify(why)}`);
    return null;
  }

  function command(run) {
    queue = queue.then(run).catch((error) => notice(String(error)));
    return queue;
  }

  async function sendTarget(x, y, theta, what) {
    const accepted = await post("/target", { x, y, theta: wrap(theta), frame: "world" });
    if (accepted) {
      monitor.localTarget = { ...accepted, at: performance.now() };
      notice(`${what}: ${poseText(accepted.x, accepted.y, accepted.theta).replace("\n", "  ")}`);
    }
  }

  function stop() {
    return command(async () => {
      monitor.localTarget = null;
      if (await post("/stop")) notice("stop sent");
    });
  }

  function measuredBase() {
    const base = monitor.frame && monitor.frame.state.base;
    return base ? { x: base[0], y: base[1], theta: base[5] } : null;
  }

  // The pose a nudge starts from, as the terminal operator's: the target, else the base.
  function reference() {
    const local = monitor.localTarget;
    const shown = monitor.frame && monitor.frame.state.target;
    if (local && performance.now() - local.at < LOCAL_TARGET_MS && (!shown || shown.t <= local.t)) return local;
    return shown || measuredBase();
  }

  function nudge(move, name) {
    // The step size is the one at the key press: a '+' pressed after a move must not
    // enlarge that move, which may still wait in the queue for the previous answer.
    const c = monitor.config;
    const [forward, left, turn] = move;
    const dx = forward * monitor.stepLevel * c.linear_step_increment_m;
    const dy = left * monitor.stepLevel * c.linear_step_increment_m;
    const dtheta = turn * monitor.stepLevel * c.angular_step_increment_rad;
    return command(async () => {
      const from = reference();
      if (!from) {
        notice("no robot state yet: nothing to move relative to");
        return;
      }
      const cos = Math.cos(from.theta);
      const sin = Math.sin(from.theta);
      const goal = {
        x: from.x + cos * dx - sin * dy,
        y: from.y + sin * dx + cos * dy,
        theta: from.theta + dtheta,
      };
      const base = measuredBase();
      if (base) {
        const lead = Math.hypot(goal.x - base.x, goal.y - base.y);
        const before = Math.hypot(from.x - base.x, from.y - base.y);
        // Moves that bring the goal back towards the robot are always allowed.
        if (lead > c.max_lead_m + 1e-9 && lead > before + 1e-9) {
          notice(`not sent: ${lead.toFixed(2)} m ahead of the robot (limit ${c.max_lead_m} m)`);
          return;
        }
      }
      await sendTarget(goal.x, goal.y, goal.theta, `sent target: ${name}`);
    });
  }

  let lastRepeat = 0;

  function onKey(event) {
    if (event.target instanceof HTMLInputElement || !monitor.config) return;
    if (event.ctrlKey || event.metaKey || event.altKey) return;
    const token = ARROW_TOKENS[event.key] || event.key;
    const c = monitor.config;
    const name = c.keys[token] || c.keys[token.toLowerCase()];
    if (!name) return;
    if (c.moves[name]) {
      event.preventDefault();
      const now = performance.now();
      if (event.repeat && now - lastRepeat < REPEAT_MS) return;
      lastRepeat = now;
      nudge(c.moves[name], name);
    } else if (name === "step size up" || name === "step size down") {
      const level = monitor.stepLevel + (name === "step size up" ? 1 : -1);
      monitor.stepLevel = Math.min(c.max_step_level, Math.max(c.min_step_level, level));
      $("step-size").textContent = stepSizeText();
      notice(`step size ${stepSizeText()}`);
    } else if (name === "stop") {
      stop();
    } else if (name === "help") {
      document.querySelector("details").open = !document.querySelector("details").open;
    } else {
      return; // quit: a page is closed, not quit
    }
    event.preventDefault(); // arrows and space would scroll
  }

  // -- pointer: click for the position, drag for the yaw -------------------------------
  function dragLine(start, end) {
    const marker = $("drag-marker");
    marker.setAttribute("transform", `translate(${start.x},${start.y})`);
    const line = marker.querySelector("line");
    line.setAttribute("x2", end.x - start.x);
    line.setAttribute("y2", end.y - start.y);
  }

  map.addEventListener("pointerdown", (event) => {
    if (event.button !== 0) return;
    map.setPointerCapture(event.pointerId);
    const start = monitor.clientToWorld(event.clientX, event.clientY);
    monitor.dragging = { start, clientX: event.clientX, clientY: event.clientY };
    $("drag-marker").classList.remove("hidden");
    dragLine(start, start);
  });
  map.addEventListener("pointermove", (event) => {
    const at = monitor.clientToWorld(event.clientX, event.clientY);
    const drag = monitor.dragging;
    let text = `x ${fmt(at.x, 2)}  y ${fmt(at.y, 2)} m`;
    if (drag) {
      dragLine(drag.start, at);
      text += `  yaw ${fmt(deg(Math.atan2(at.y - drag.start.y, at.x - drag.start.x)), 0)}°`;
    }
    $("pointer").textContent = text;
  });
  map.addEventListener("pointerup", (event) => {
    const drag = monitor.dragging;
    if (!drag) return;
    monitor.dragging = null;
    $("drag-marker").classList.add("hidden");
    const end = monitor.clientToWorld(event.clientX, event.clientY);
    const pixels = Math.hypot(event.clientX - drag.clientX, event.clientY - drag.clientY);
    command(async () => {
      const from = reference();
      const theta =
        pixels >= DRAG_MIN_PX ? Math.atan2(end.y - drag.start.y, end.x - drag.start.x) : from ? from.theta : 0;
      await sendTarget(drag.start.x, drag.start.y, theta, "sent target");
    });
  });
  map.addEventListener("pointercancel", () => {
    monitor.dragging = null;
    $("drag-marker").classList.add("hidden");
  });
  map.addEventListener(
    "wheel",
    (event) => {
      event.preventDefault();
      zoom(event.deltaY < 0 ? 1.15 : 1 / 1.15);
    },
    { passive: false },
  );

  // For the other controls of the page (gamepad.js).
  monitor.post = post;
  monitor.stop = stop;
  monitor.notice = notice;

  $("stop").addEventListener("click", () => stop());
  $("zoom-in").addEventListener("click", () => zoom(1.4));
  $("zoom-out").addEventListener("click", () => zoom(1 / 1.4));
  $("follow").addEventListener("change", (event) => {
    view.follow = event.target.checked;
    view.placed = false;
  });
  $("drag-marker").classList.add("hidden");
  document.addEventListener("keydown", onKey);
  window.addEventListener("resize", applyView);
  applyView();
  connect();
})();
