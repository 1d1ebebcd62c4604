// railstep monitor, optional 3D view: the same frame seen in perspective on a canvas.
// Plain canvas 2D with a hand-written pinhole camera orbiting the robot (drag to orbit,
// wheel to zoom); commands stay on the top view, where a click means a ground point.
"use strict";
(() => {
  const monitor = window.railstepMonitor;
  const canvas = document.getElementById("view3d");
  const toggle = document.getElementById("toggle-3d");
  if (!monitor || !canvas || !toggle) return;
  const ctx = canvas.getContext("2d");
  const camera = { yaw: -2.4, pitch: 0.55, distance: 2.2, fov: 0.9 };
  const SOLE_HEIGHT_M = 0.02; // drawn thickness of a sole
  const GRID_M = 0.1;
  const GRID_HALF_M = 1.5;
  let orbit = null;

  const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
  const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  const unit = (a) => {
    const n = Math.hypot(a[0], a[1], a[2]) || 1;
    return [a[0] / n, a[1] / n, a[2] / n];
  };

  // A camera looking at `center` (world m) from the orbit angles; returns world -> pixels.
  function projector(center, width, height) {
    const c = Math.cos(camera.pitch);
    const eye = [
      center[0] + camera.distance * c * Math.cos(camera.yaw),
      center[1] + camera.distance * c * Math.sin(camera.yaw),
      center[2] + camera.distance * Math.sin(camera.pitch),
    ];
    const forward = unit(sub(center, eye));
    const right = unit(cross(forward, [0, 0, 1]));
    const up = cross(right, forward);
    const focal = height / (2 * Math.tan(camera.fov / 2));
    return (p) => {
      const v = sub(p, eye);
      const depth = dot(v, forward);
      if (depth < 0.05) return null; // behind the camera
      return [width / 2 + (focal * dot(v, right)) / depth, height / 2 - (focal * dot(v, up)) / depth];
    };
  }

  function path(project, points, close) {
    const screen = points.map(project);
    if (screen.some((p) => p === null) || screen.length < 2) return false;
    ctx.beginPath();
    ctx.moveTo(screen[0][0], screen[0][1]);
    for (const p of screen.slice(1)) ctx.lineTo(p[0], p[1]);
    if (close) ctx.closePath();
    return true;
  }

  function stroke(project, points, color, width, close = false) {
    if (!path(project, points, close)) return;
    ctx.strokeStyle = color;
    ctx.lineWidth = width;
    ctx.stroke();
  }

  function fill(project, points, color) {
    if (!path(project, points, true)) return;
    ctx.fillStyle = color;
    ctx.fill();
  }

  const onGround = (poly, z = 0) => poly.map((p) => [p[0], p[1], z]);

  function sole(project, poly, z, color) {
    const bottom = onGround(poly, z);
    const top = onGround(poly, z + SOLE_HEIGHT_M);
    fill(project, top, color + "99");
    stroke(project, top, color, 1.5, true);
    stroke(project, bottom, color, 1, true);
    for (let k = 0; k < bottom.length; k += 1) stroke(project, [bottom[k], top[k]], color, 1);
  }

  function draw(frame) {
    const width = (canvas.width = canvas.clientWidth);
    const height = (canvas.height = canvas.clientHeight);
    ctx.clearRect(0, 0, width, height);
    const scene = frame.scene;
    const state = frame.state;
    const base = state.base;
    const center = base ? [base[0], base[1], 0.3] : [0, 0, 0.3];
    const project = projector(center, width, height);

    const gx = Math.round(center[0] / GRID_M) * GRID_M;
    const gy = Math.round(center[1] / GRID_M) * GRID_M;
    for (let d = -GRID_HALF_M; d <= GRID_HALF_M + 1e-9; d += GRID_M) {
      stroke(project, [[gx + d, gy - GRID_HALF_M, 0], [gx + d, gy + GRID_HALF_M, 0]], "#e2e2e2", 1);
      stroke(project, [[gx - GRID_HALF_M, gy + d, 0], [gx + GRID_HALF_M, gy + d, 0]], "#e2e2e2", 1);
    }
    if (scene.landing_area) fill(project, onGround(scene.landing_area.polygon), "#9ccc6555");
    if (scene.rail) stroke(project, [[...scene.rail.start.slice(0, 2), 0], [...scene.rail.goal.slice(0, 2), 0]], "#00838f", 2);
    if (scene.target_stance) {
      fill(project, onGround(scene.target_stance.left), "#ffc10755");
      fill(project, onGround(scene.target_stance.right), "#ffc10755");
    }
    if (scene.com_path.length > 1) stroke(project, onGround(scene.com_path), "#2e7d32", 2);
    if (scene.base_path.length > 1) stroke(project, onGround(scene.base_path), "#7b1fa2", 1.5);
    for (const step of scene.planned) {
      stroke(project, onGround(step.polygon), step.swing === "left" ? "#1f77b4" : "#d62728", 1, true);
    }
    if (scene.target) {
      const [x, y, theta] = scene.target;
      stroke(project, [[x, y, 0], [x + 0.15 * Math.cos(theta), y + 0.15 * Math.sin(theta), 0]], "#e65100", 3);
    }
    if (scene.feet && state.left_foot && state.right_foot) {
      sole(project, scene.feet.left, state.left_foot[2], "#1f77b4");
      sole(project, scene.feet.right, state.right_foot[2], "#d62728");
      if (base) {
        // Legs as straight lines from the base to the soles: where the body stands, not joints.
        const hip = [base[0], base[1], base[2]];
        stroke(project, [hip, [state.left_foot[0], state.left_foot[1], state.left_foot[2] + SOLE_HEIGHT_M]], "#555", 2);
        stroke(project, [hip, [state.right_foot[0], state.right_foot[1], state.right_foot[2] + SOLE_HEIGHT_M]], "#555", 2);
        stroke(project, [[base[0], base[1], 0], hip], "#7b1fa255", 1);
        const heading = [base[0] + 0.12 * Math.cos(base[5]), base[1] + 0.12 * Math.sin(base[5]), base[2]];
        stroke(project, [hip, heading], "#7b1fa2", 3);
        const p = project(hip);
        if (p) {
          ctx.fillStyle = "#7b1fa2";
          ctx.beginPath();
          ctx.arc(p[0], p[1], 6, 0, 2 * Math.PI);
          ctx.fill();
        }
      }
    }
  }

  monitor.show3d = false;
  monitor.draw3d = draw;
  toggle.addEventListener("click", () => {
    monitor.show3d = !monitor.show3d;
    canvas.classList.toggle("hidden", !monitor.show3d);
    document.getElementById("map").classList.toggle("hidden", monitor.show3d);
    toggle.textContent = monitor.show3d ? "top view" : "3D";
    if (monitor.show3d && monitor.frame) draw(monitor.frame);
  });
  canvas.addEventListener("pointerdown", (event) => {
    canvas.setPointerCapture(event.pointerId);
    orbit = { x: event.clientX, y: event.clientY, yaw: camera.yaw, pitch: camera.pitch };
  });
  canvas.addEventListener("pointermove", (event) => {
    if (!orbit) return;
    camera.yaw = orbit.yaw - (event.clientX - orbit.x) * 0.01;
    camera.pitch = Math.min(1.5, Math.max(0.05, orbit.pitch + (event.clientY - orbit.y) * 0.01));
  });
  canvas.addEventListener("pointerup", () => {
    orbit = null;
  });
  canvas.addEventListener(
    "wheel",
    (event) => {
      event.preventDefault();
      camera.distance = Math.min(10, Math.max(0.5, camera.distance * (event.deltaY < 0 ? 0.87 : 1.15)));
    },
    { passive: false },
  );
})();
