"""A robot faster than real time gives the navigator the robot time it has at real time:
router, robot (--speed 0: as fast as it goes, lockstep on the control link) and pattern
generator as real processes, and a navigator in this process (a real NavigatorNode on the bus)
that answers each step request SLOW_ANSWER_S of wall time late. At 2x or more (this stack runs
3-4x on two cores) that is past the 0.04 s of robot time before the next step's lock: without
the wait such a step came too late and was deferred behind a stop. The pattern generator holds
the robot until each answer is in (at most 0.04 s of wall time from the request), so the walk
goes on step after step.
"""

from __future__ import annotations

import math
import queue
import re
import tempfile
import threading
import time
from pathlib import Path

import pytest

from schemas import MILESTONE_KEY, ROBOT_VIEW_KEY, STEP_REQUEST_KEY, Milestone, Target
from services.navigator.node import NavigatorNode
from services.navigator.robot_params import robot_navigator_params
from tests.processes import client_bus, client_flags, start, stop
from tests.test_bus import free_tcp_endpoint
from tests.waiting import Inbox, wait_until

pytestmark = pytest.mark.timeout(180)

PATIENCE_S = 60.0
SLOW_ANSWER_S = 0.02  # wall s from a step request to its answer; 0.04 s is the wait's bound
GOAL = (0.6, 0.2, 1.2)  # x, y (m), theta (rad): over ten steps
ARRIVED_M = 0.05
HELD = re.compile(r"held (\d+) states for the navigator's answer .* (\d+) answers came later")


class SlowNavigator:
    """A NavigatorNode on ``bus``: the robot's view in, each step request answered after
    SLOW_ANSWER_S on a worker thread (not zenoh's callback thread), its milestones out."""

    def __init__(self, bus) -> None:  # type: ignore[no-untyped-def]
        self.bus, self.node = bus, NavigatorNode(robot_navigator_params())
        self.lock = threading.Lock()
        self.requests: queue.Queue = queue.Queue()
        self.answered = 0
        bus.subscribe(ROBOT_VIEW_KEY, self._view)
        bus.subscribe(STEP_REQUEST_KEY, lambda _k, m: self.requests.put((time.monotonic(), m)))
        self._worker = threading.Thread(target=self._answer, daemon=True)
        self._worker.start()

    def _view(self, _key, state) -> None:  # type: ignore[no-untyped-def]
        with self.lock:
            self.node.on_robot_state(state)

    def target(self, target: Target) -> None:
        """Hand the node ``target``; publish the milestones it answers."""
        with self.lock:
            self._publish(self.node.on_target(target))

    def _answer(self) -> None:
        while True:
            heard, request = self.requests.get()
            time.sleep(max(0.0, heard + SLOW_ANSWER_S - time.monotonic()))
            with self.lock:
                self._publish(self.node.on_step_request(request))
                self.answered += 1

    def _publish(self, replies) -> None:  # type: ignore[no-untyped-def]
        for reply in replies:
            if isinstance(reply, Milestone):
                self.bus.publish(MILESTONE_KEY, reply)


def test_a_robot_faster_than_real_time_waits_for_a_slow_navigators_answers_and_never_stops(
    tmp_path: Path,
) -> None:
    router = free_tcp_endpoint()
    state_dir = tempfile.mkdtemp(prefix="rs-")  # short: the link's unix socket lives there
    flags = [*client_flags(router), "--insecure", "--state-dir", state_dir]
    logs = {name: tmp_path / f"{name}.log" for name in ("router", "robot", "pg")}
    processes = [
        start("services.router", "--listen", router, stderr=logs["router"].open("w")),
        start("services.robot", "--speed", "0", *flags, stderr=logs["robot"].open("w"),
              stdout=(tmp_path / "robot.out").open("w")),
        start("services.pattern_generator", *flags, stderr=logs["pg"].open("w")),
    ]  # fmt: skip
    try:
        with client_bus(router) as bus:
            assert bus.wait_for_services(["robot", "pattern-generator"], PATIENCE_S)
            views = Inbox()
            bus.subscribe(ROBOT_VIEW_KEY, views)
            navigator = SlowNavigator(bus)
            assert wait_until(lambda: len(views.messages()) > 0, PATIENCE_S)
            x, y, theta = GOAL
            goal = Target(t=0.0, x=x, y=y, theta=theta, source="test")

            def walking() -> bool:  # the first milestone may find no subscriber yet
                navigator.target(goal)
                time.sleep(0.3)
                return any(v.walking for v in views.messages()[-20:])

            assert wait_until(walking, PATIENCE_S)

            def arrived() -> bool:
                last = views.messages()[-1]
                off = math.hypot(last.base[0] - x, last.base[1] - y)
                return not last.walking and off < ARRIVED_M

            assert wait_until(arrived, PATIENCE_S), views.messages()[-1]
            answered = navigator.answered
            steps = max(v.step for v in views.messages())
    finally:
        stop(processes[1:])
        stop(processes[:1])
    pg_log = logs["pg"].read_text()
    held = HELD.search(pg_log)
    assert held, pg_log[-2000:]
    waits, late = int(held[1]), int(held[2])
    assert not any(v.fallen for v in views.messages())
    assert answered >= 8, answered
    # Answers held the robot, none came past the wait, no step was deferred behind a stop.
    assert waits >= 1 and late == 0, (held[0], answered, steps)
    assert "deferred" not in pg_log, pg_log[-2000:]
    print(held[0], f"({answered} answers, {steps} steps)")
