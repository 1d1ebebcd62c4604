"""A navigator killed with -9 mid-walk and started again, with no api running: real router,
recorder (the latch that holds the goal memory), kinematic robot, pattern generator and
navigator, each its own process over zenoh on loopback.

The new navigator reads the goal memory the recorder latched and walks on to the target sent
once before the kill; killed while a held stick drove the walk, whose stream ended with it,
it stops (the stick is older than the steer timeout) and the robot stands.
"""

from __future__ import annotations

import math
import signal
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from subprocess import Popen

import pytest

from schemas import (
    HEARTBEAT_KEY,
    MILESTONE_KEY,
    NAVIGATOR_GOAL_KEY,
    ROBOT_VIEW_KEY,
    STEER_KEY,
    STOP_KEY,
    TARGET_KEY,
    Heartbeat,
    Milestone,
    NavigatorGoal,
    RobotState,
    Steer,
    StopCommand,
    Target,
)
from services.common.bus import ZenohBus
from tests.processes import client_bus, client_flags, publish_until_walking, start, stop
from tests.test_bus import Inbox, free_tcp_endpoint
from tests.waiting import wait_until

PATIENCE_S = 60.0  # a safety net on a loaded machine, not a performance claim
WALK_M = 0.6  # long enough to be mid-walk at the kill, with steps left after it
MID_WALK_M = 0.1  # killed once the base is this far along
ARRIVED_M = 0.05
STANDING_STATES = 40  # consecutive robot views (40 Hz, 1 s) standing: the walk is over
STICK_PERIOD_S = 0.05  # the test's stick stream, 20 Hz, well inside the steer timeout
BEAT_PERIOD_S = 0.1  # the test's operator heartbeats, as railstep operator sends them
STOPPED_WITHIN_M = 0.25  # a stop ends the step in progress and the next one locked in

pytestmark = pytest.mark.timeout(300)


@dataclass
class Walk:
    """The processes (the navigator last), the test's bus and what it hears."""

    router: str
    processes: list[Popen]
    bus: ZenohBus
    views: Inbox
    milestones: Inbox
    stops: Inbox
    targets: Inbox

    def base(self) -> tuple[float, float]:
        state = self.views.messages()[-1]
        return state.base[0], state.base[1]

    def standing_still(self) -> bool:
        recent = self.views.messages()[-STANDING_STATES:]
        return len(recent) == STANDING_STATES and not any(s.walking for s in recent)

    def memory(self) -> NavigatorGoal | None:
        goal = self.bus.get_latest(NAVIGATOR_GOAL_KEY, 1.0)
        assert goal is None or isinstance(goal, NavigatorGoal)
        return goal

    def memory_says(self, command: str) -> bool:
        """The latched memory holds ``command``."""
        memory = self.memory()
        return memory is not None and memory.command == command

    def memory_is(self, fields: dict) -> bool:
        """The latched memory has these ``fields`` (a target compared to the micrometre)."""
        memory = self.memory()
        if memory is None:
            return False
        found = memory.model_dump(include=set(fields))
        if found.get("target") is not None:
            found["target"] = tuple(round(v, 6) for v in found["target"])
            fields = {**fields, "target": tuple(round(v, 6) for v in fields["target"])}
        return found == fields

    def walk_mid_way(self, goal: Target) -> None:
        """Send ``goal`` until the robot walks, and wait until it is MID_WALK_M along."""
        x0, y0 = self.base()
        assert publish_until_walking(self.bus, self.views, goal, PATIENCE_S)
        assert wait_until(lambda: self.memory_says("target"), PATIENCE_S)
        assert wait_until(
            lambda: math.hypot(self.base()[0] - x0, self.base()[1] - y0) >= MID_WALK_M, PATIENCE_S
        )

    def arrived(self, goal: Target) -> Callable[[], bool]:
        """Standing still within ARRIVED_M of ``goal``."""

        def check() -> bool:
            x, y = self.base()
            return self.standing_still() and math.hypot(x - goal.x, y - goal.y) <= ARRIVED_M

        return check

    def stopped_by_a_navigator(self, since: int, why: str) -> Callable[[], bool]:
        """A navigator's stop, its reason naming ``why``, heard after the first ``since``."""

        def check() -> bool:
            new = self.stops.messages()[since:]
            return any(
                isinstance(s, StopCommand) and s.source == "navigator" and why in s.reason
                for s in new
            )

        return check

    def kill_and_restart_navigator(self) -> tuple[float, float]:
        """kill -9 the navigator, start a new one once it is seen gone; the base at the kill."""
        old = self.processes[-1]
        old.send_signal(signal.SIGKILL)
        at_kill = self.base()
        old.wait()
        assert self.bus.wait_for_services_gone(["navigator"], PATIENCE_S)
        self.processes[-1] = start("services.navigator", *client_flags(self.router))
        assert self.bus.wait_for_services(["navigator"], PATIENCE_S)
        return at_kill


@contextmanager
def repeating(send: Callable[[], None], period_s: float) -> Iterator[None]:
    """``send()`` every ``period_s`` s on a thread of its own until the block ends."""
    running = threading.Event()
    running.set()

    def loop() -> None:
        while running.is_set():
            send()
            time.sleep(period_s)

    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    try:
        yield
    finally:
        running.clear()
        thread.join()


def beat(bus: ZenohBus) -> Callable[[], None]:
    """One operator heartbeat per call, numbered."""
    seq = iter(range(1 << 30))
    return lambda: bus.publish(
        HEARTBEAT_KEY, Heartbeat(t=time.time(), source="test", seq=next(seq))
    )


def goal_ahead(walk: Walk, sign: float = 1.0) -> Target:
    """A world target WALK_M ahead of (``sign`` -1: behind) the robot's base."""
    x, y = walk.base()
    return Target(t=time.time(), x=x + sign * WALK_M, y=y, theta=0.0, source="test")


@pytest.fixture(scope="module")
def walk(tmp_path_factory) -> Iterator[Walk]:
    router = free_tcp_endpoint()
    client = client_flags(router)
    logs: Path = tmp_path_factory.mktemp("logs")
    processes = [
        start("services.router", "--listen", router),
        start("services.recorder", "--log-dir", str(logs), *client),
        start("services.robot", "--backend", "kinematic", *client),
        start("services.pattern_generator", *client),
        start("services.navigator", *client),
    ]
    try:
        with client_bus(router) as bus:
            heard = (ROBOT_VIEW_KEY, MILESTONE_KEY, STOP_KEY, TARGET_KEY)
            inboxes = [Inbox() for _ in heard]
            for key, inbox in zip(heard, inboxes, strict=True):
                bus.subscribe(key, inbox)
            services = ["recorder", "robot", "pattern-generator", "navigator"]
            assert bus.wait_for_services(services, PATIENCE_S), bus.alive_services()
            assert "api" not in bus.alive_services()  # nobody but the navigator side resumes
            assert inboxes[0].wait_count(1)
            yield Walk(router, processes, bus, *inboxes)
    finally:
        stop(processes)


def test_a_navigator_killed_mid_walk_goes_on_to_the_target_from_its_latched_memory(walk):
    goal = goal_ahead(walk)
    walk.walk_mid_way(goal)
    targets_sent = len(walk.targets.items)

    at_kill = walk.kill_and_restart_navigator()
    since = len(walk.milestones.items)
    assert wait_until(walk.arrived(goal), PATIENCE_S), (at_kill, walk.base(), goal)
    resumed = [m for m in walk.milestones.messages()[since:] if isinstance(m, Milestone)]
    assert any(m.swing is not None for m in resumed)  # the new navigator walked it there
    assert all(m.target[:2] == pytest.approx((goal.x, goal.y)) for m in resumed)
    assert len(walk.targets.items) == targets_sent  # nobody sent the target again
    expected = {"command": "target", "target": (goal.x, goal.y, 0.0), "deadman_armed": False}
    assert wait_until(lambda: walk.memory_is(expected), PATIENCE_S), walk.memory()


def test_a_navigator_killed_while_a_held_stick_walked_stands_after_its_restart(walk):
    def stick() -> None:
        walk.bus.publish(STEER_KEY, Steer(t=time.time(), x=1.0, y=0.0, yaw=0.0, source="test"))

    x0, _ = walk.base()
    with repeating(stick, STICK_PERIOD_S):  # the stick's stream ends with the navigator
        assert wait_until(lambda: walk.base()[0] >= x0 + MID_WALK_M, PATIENCE_S)
        assert wait_until(lambda: walk.memory_says("steer"))
    stops_before = len(walk.stops.items)
    at_kill = walk.kill_and_restart_navigator()

    stopped = walk.stopped_by_a_navigator(stops_before, "stick")
    assert wait_until(stopped, PATIENCE_S), walk.stops.messages()
    assert wait_until(walk.standing_still, PATIENCE_S)
    x, y = walk.base()
    assert math.hypot(x - at_kill[0], y - at_kill[1]) <= STOPPED_WITHIN_M, (at_kill, (x, y))
    assert wait_until(lambda: walk.memory_says("stop"), PATIENCE_S), walk.memory()


def test_with_the_operator_still_beating_the_new_navigator_walks_on(walk):
    goal = goal_ahead(walk, -1.0)
    with repeating(beat(walk.bus), BEAT_PERIOD_S):
        walk.walk_mid_way(goal)
        assert wait_until(lambda: getattr(walk.memory(), "deadman_armed", False), PATIENCE_S)
        walk.kill_and_restart_navigator()
        assert wait_until(walk.arrived(goal), PATIENCE_S), (walk.base(), goal)
        expected = {"command": "target", "deadman_armed": True}
        assert wait_until(lambda: walk.memory_is(expected), PATIENCE_S), walk.memory()


def test_an_operator_gone_with_the_navigator_stops_the_new_one(walk):
    """The heartbeats end at the kill: the new navigator's dead-man, armed from the memory,
    hears none within its timeout and stops the robot instead of walking on."""
    goal = goal_ahead(walk)
    with repeating(beat(walk.bus), BEAT_PERIOD_S):
        walk.walk_mid_way(goal)
        assert wait_until(lambda: getattr(walk.memory(), "deadman_armed", False), PATIENCE_S)
    stops_before = len(walk.stops.items)
    at_kill = walk.kill_and_restart_navigator()

    stopped = walk.stopped_by_a_navigator(stops_before, "heartbeat")
    assert wait_until(stopped, PATIENCE_S), walk.stops.messages()
    assert wait_until(walk.standing_still, PATIENCE_S)
    x, y = walk.base()
    assert math.hypot(x - at_kill[0], y - at_kill[1]) <= STOPPED_WITHIN_M, (at_kill, (x, y))
    assert math.hypot(x - goal.x, y - goal.y) > ARRIVED_M
    expected = {"command": "stop", "deadman_armed": False}
    assert wait_until(lambda: walk.memory_is(expected), PATIENCE_S), walk.memory()
    assert all(isinstance(s, RobotState) and not s.fallen for s in walk.views.messages())
