// railstep monitor: steer with any gamepad the browser sees (the Gamepad API).
// Left stick: forward/back (x) and sideways (y); right stick: turn (yaw); the bottom face
// button (A / cross, buttons[0] of the standard mapping): stop. While a stick is off centre
// the page streams it to POST /steer; back at centre it sends one centred stick, which stops
// the robot; if the stream dies the navigator stops on its own after 0.5 s without a stick.
// Axes follow schemas.Steer: fractions in [-1, 1] of the largest step, body frame.
"use strict";
(() => {
  const monitor = window.railstepMonitor;
  const $ = (id) => document.getElementById(id);
  const STREAM_MS = 50; // 20 sticks a second: ten per 0.5 s stick timeout, within the budget
  const DEAD_ZONE = 0.12; // a resting stick reads up to ~0.1 on common pads
  const STOP_BUTTON = 0;
  const CENTRED = { x: 0, y: 0, yaw: 0 };

  const pad = {
    id: null, // the gamepad in use
    stick: { ...CENTRED }, // what it points at now, after the dead zone
    streaming: false, // a stick off centre is being streamed
    latched: false, // stopped with a stick held: wait for the centre before streaming again
    stopHeld: false,
    sent: 0, // sticks the api accepted
    releases: 0, // centred sticks the api accepted (each stops the walk it ended)
  };
  monitor.gamepad = pad;

  // The dead zone removed and the rest rescaled so that a full deflection is still 1.
  function shaped(value) {
    const magnitude = Math.abs(value || 0);
    if (magnitude <= DEAD_ZONE) return 0;
    const scaled = Math.min(1, (magnitude - DEAD_ZONE) / (1 - DEAD_ZONE));
    return Math.round(Math.sign(value) * scaled * 1000) / 1000 || 0; // no -0
  }

  function centred(stick) {
    return stick.x === 0 && stick.y === 0 && stick.yaw === 0;
  }

  function connectedPad() {
    const pads = navigator.getGamepads ? Array.from(navigator.getGamepads()) : [];
    return pads.find((gp) => gp && gp.connected && gp.axes.length >= 2) || null;
  }

  // Screen axes point right and down; the robot's x is forward (stick up), y left, yaw
  // counter-clockwise (right stick to the left).
  function stickOf(gp) {
    return {
      x: shaped(-gp.axes[1]),
      y: shaped(-gp.axes[0]),
      yaw: gp.axes.length >= 3 ? shaped(-gp.axes[2]) : 0,
    };
  }

  // One request in flight at most; a stick read meanwhile replaces any waiting one, so a
  // slow answer never builds a queue of stale sticks.
  let inFlight = false;
  let waiting = null;
  async function send(stick) {
    if (inFlight) {
      waiting = stick;
      return;
    }
    inFlight = true;
    try {
      if (await monitor.post("/steer", stick)) {
        pad.sent += 1;
        if (centred(stick)) pad.releases += 1;
      }
    } finally {
      inFlight = false;
    }
    if (waiting) {
      const next = waiting;
      waiting = null;
      send(next);
    }
  }

  function draw(stick) {
    const left = $("stick-left");
    const right = $("stick-right");
    // Drawn as the stick is held: up is forward, left is left.
    left.setAttribute("cx", -1.2 - stick.y);
    left.setAttribute("cy", -stick.x);
    right.setAttribute("cx", 1.2 - stick.yaw);
    const status = $("gamepad-status");
    status.textContent = pad.id
      ? `${pad.id.slice(0, 40)}: ${pad.streaming ? "steering" : pad.latched ? "stopped, centre the sticks" : "centred"}`
      : "no gamepad: connect one and press a button";
    const box = $("gamepad");
    box.dataset.x = stick.x;
    box.dataset.y = stick.y;
    box.dataset.yaw = stick.yaw;
    box.classList.toggle("streaming", pad.streaming);
  }

  function tick() {
    const gp = connectedPad();
    pad.id = gp ? gp.id : null;
    const stick = gp ? stickOf(gp) : { ...CENTRED };
    pad.stick = stick;
    const stopPressed = Boolean(gp && gp.buttons[STOP_BUTTON] && gp.buttons[STOP_BUTTON].pressed);
    const offCentre = !centred(stick);
    if (stopPressed && !pad.stopHeld) {
      pad.streaming = false;
      pad.latched = offCentre;
      monitor.stop();
    } else if (!offCentre) {
      pad.latched = false;
      if (pad.streaming) send({ ...CENTRED }); // released: the robot stops where it is
      pad.streaming = false;
    } else if (!pad.latched && !stopPressed) {
      pad.streaming = true;
      send(stick);
    }
    pad.stopHeld = stopPressed;
    draw(stick);
  }

  window.addEventListener("gamepadconnected", (event) =>
    monitor.notice(`gamepad connected: ${event.gamepad.id}; left stick walks, right turns, A stops`),
  );
  window.addEventListener("gamepaddisconnected", () => monitor.notice("gamepad disconnected"));
  setInterval(tick, STREAM_MS);
  draw(pad.stick);
})();
