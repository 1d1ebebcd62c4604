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
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from subprocess import Popen

import pytest

from schemas import (
    MILESTONE_KEY,
    NAVIGATOR_GOAL_KEY,
    ROBOT_VIEW_KEY,
    STEER_KEY,
    STOP_KEY,
    TARGET_KEY,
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
    x0, y0 = walk.base()
    goal = Target(t=time.time(), x=x0 + WALK_M, y=y0, theta=0.0, source="test")
    assert publish_until_walking(walk.bus, walk.views, goal, PATIENCE_S)
    assert wait_until(lambda: (walk.memory() or goal).command == "target", PATIENCE_S)
    assert wait_until(lambda: walk.base()[0] >= x0 + MID_WALK_M, PATIENCE_S)
    targets_sent = len(walk.targets.items)

    at_kill = walk.kill_and_restart_navigator()
    since = len(walk.milestones.items)

    def arrived() -> bool:
        x, y = walk.base()
        return walk.standing_still() and math.hypot(x - goal.x, y - goal.y) <= ARRIVED_M

    assert wait_until(arrived, PATIENCE_S), (at_kill, walk.base(), goal)
    resumed = [m for m in walk.milestones.messages()[since:] if isinstance(m, Milestone)]
    assert any(m.swing is not None for m in resumed)  # the new navigator walked it there
    assert all(m.target[:2] == pytest.approx((goal.x, goal.y)) for m in resumed)
    assert len(walk.targets.items) == targets_sent  # nobody sent the target again
    assert walk.memory() == NavigatorGoal(
        t=walk.memory().t, command="target", target=(goal.x, goal.y, 0.0), deadman_armed=False
    )


def test_a_navigator_killed_while_a_held_stick_walked_stands_after_its_restart(walk):
    streaming = threading.Event()
    streaming.set()

    def hold_stick() -> None:
        while streaming.is_set():
            walk.bus.publish(STEER_KEY, Steer(t=time.time(), x=1.0, y=0.0, yaw=0.0, source="test"))
            time.sleep(STICK_PERIOD_S)

    holder = threading.Thread(target=hold_stick, daemon=True)
    x0, _ = walk.base()
    holder.start()
    try:
        assert wait_until(lambda: walk.base()[0] >= x0 + MID_WALK_M, PATIENCE_S)
        assert (walk.memory() or NavigatorGoal(t=0, command=None, deadman_armed=False)).stick
    finally:
        streaming.clear()  # the stick's stream ends with the navigator
        holder.join()
    stops_before = len(walk.stops.items)
    at_kill = walk.kill_and_restart_navigator()

    def stopped_by_the_new_navigator() -> bool:
        new = walk.stops.messages()[stops_before:]
        return any(isinstance(s, StopCommand) and "stick" in s.reason for s in new)

    assert wait_until(stopped_by_the_new_navigator, PATIENCE_S), walk.stops.messages()
    assert wait_until(walk.standing_still, PATIENCE_S)
    x, y = walk.base()
    assert math.hypot(x - at_kill[0], y - at_kill[1]) <= STOPPED_WITHIN_M, (at_kill, (x, y))
    memory = walk.memory()
    assert memory is not None and memory.command == "stop", memory
    views = walk.views.messages()
    assert all(isinstance(s, RobotState) and not s.fallen for s in views)
