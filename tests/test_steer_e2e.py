"""Steering the real stack: `railstep up` at 4x (real Zenoh on loopback, real PyBullet, real
uvicorn). A stick streamed over REST walks the robot forward step after step, releasing it
stands the robot in its canonical stance, and the stop is on railstep/stop; a /ws/steer stream
that closes stops the robot too."""

from __future__ import annotations

import json
import math
import threading
import time

from websockets.sync.client import connect

from schemas import PLAN_KEY, STOP_KEY, NavigatorPlan, StopCommand
from tests import test_stack_e2e
from tests.test_bus import Inbox
from tests.test_stack_e2e import Stack, standing_still

STREAM_PERIOD_S = 0.05  # 20 Hz, well inside the 50 Hz a stick may stream at
STEPS = 6  # steps walked on the held stick

stack = test_stack_e2e.stack  # the fixture: `railstep up` healthy, with a client bus


class StickStream:
    """POSTs a stick every STREAM_PERIOD_S from a thread until stopped."""

    def __init__(self, stack: Stack, stick: dict[str, float]) -> None:
        self.stack, self.stick, self.codes = stack, stick, []
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._done.is_set():
            self.codes.append(self.stack.post("/steer", self.stick)[0])
            self._done.wait(STREAM_PERIOD_S)

    def stop(self) -> None:
        self._done.set()
        self._thread.join(5)


def planar(state: dict) -> tuple[float, float, float]:
    x, y, _, _, _, yaw = state["base"]
    return x, y, yaw


def test_a_streamed_stick_walks_forward_and_releasing_it_stands_the_robot(stack):
    stops, plans = Inbox(), Inbox()
    stack.bus.subscribe(STOP_KEY, stops)
    stack.bus.subscribe(PLAN_KEY, plans)
    start = stack.wait(standing_still(stack))
    stream = StickStream(stack, {"x": 1.0, "y": 0.0, "yaw": 0.0})
    try:
        stack.wait(lambda: stack.state()["step"] >= start["step"] + STEPS)
        walking = stack.state()
        plan = stack.request("GET", "/plan")[1]
    finally:
        stream.stop()
    assert set(stream.codes) == {202}, stream.codes
    assert walking["mode"] == "walking" and walking["target"] is None  # a stick, not a target
    assert plan["command"] == "steer" and len(plan["steps"]) >= 2
    assert all(step["feasible"] and step["swing"] for step in plan["steps"])
    assert plan["rail"] is not None and plan["landing_area"] is not None
    # released: a centred stick
    assert stack.post("/steer", {"x": 0.0, "y": 0.0, "yaw": 0.0})[0] == 202
    released = stack.state()
    final = stack.wait(standing_still(stack))
    x0, y0, yaw0 = planar(start)
    x1, y1, yaw1 = planar(final)
    forward = (x1 - x0) * math.cos(yaw0) + (y1 - y0) * math.sin(yaw0)
    print(f"stick: {final['step'] - start['step']} steps, {forward:.3f} m forward")
    assert forward > 0.15, (start, final)  # ~0.057 m a step once under way
    assert abs(math.remainder(yaw1 - yaw0, math.tau)) < math.radians(10)
    # the step in progress ends, and the next if already locked in, then it squares up
    assert final["step"] - released["step"] <= 3, (released["step"], final["step"])
    assert final["mode"] == "standing" and final["target"] is None
    # in the canonical stance: soles side by side, facing the same way (the stop's target is
    # the stance's midpoint, so within a few mm of the measured feet)
    left, right = final["left_foot"], final["right_foot"]
    along = (left[0] - right[0]) * math.cos(yaw1) + (left[1] - right[1]) * math.sin(yaw1)
    assert abs(along) < 0.01 and abs(math.remainder(left[3] - right[3], math.tau)) < 0.03
    assert stops.wait_for(lambda items: any(m.source == "navigator" for _, m in items))
    stop = next(m for _, m in stops.items if m.source == "navigator")
    assert isinstance(stop, StopCommand) and "released" in stop.reason, stop
    assert any(isinstance(m, NavigatorPlan) and m.command == "steer" for _, m in plans.items)


def test_a_steering_websocket_that_closes_stops_the_robot(stack):
    stops = Inbox()
    stack.bus.subscribe(STOP_KEY, stops)
    start = stack.wait(standing_still(stack))
    url = f"ws://127.0.0.1:{stack.port}/ws/steer"
    with connect(url, open_timeout=10) as ws:
        deadline = time.monotonic() + 60
        while stack.state()["step"] < start["step"] + 3:
            ws.send(json.dumps({"x": 0.0, "y": 1.0, "yaw": 0.0}))  # sideways, left
            time.sleep(STREAM_PERIOD_S)
            assert time.monotonic() < deadline, "the websocket stick never walked"
    closed_at = stack.state()["step"]
    assert stops.wait_for(lambda items: any("/ws/steer" in m.reason for _, m in items))
    final = stack.wait(standing_still(stack))
    assert final["step"] - closed_at <= 3
    _, y0, _ = planar(start)
    _, y1, _ = planar(final)
    assert y1 - y0 > 0.05  # it went left


def test_a_pose_target_is_arrived_at_once_settled_and_the_plan_empties(stack):
    start = stack.wait(standing_still(stack))
    x, y, yaw = planar(start)
    goal = {"x": x + 0.1 * math.cos(yaw), "y": y + 0.1 * math.sin(yaw), "theta": yaw + 0.3}
    assert stack.post("/target", goal)[0] == 202
    walking = stack.wait(lambda: (s := stack.state())["mode"] == "walking" and s)
    assert walking["arrived"] is False
    final = stack.wait(lambda: (s := stack.state())["arrived"] and s)
    assert final["mode"] == "standing" and final["target"] is not None
    plan = stack.wait(lambda: (p := stack.request("GET", "/plan")[1])["steps"] == [] and p)
    assert plan["command"] == "target" and plan["rail"] is None
