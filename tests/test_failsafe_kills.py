"""Each service of `railstep up` (router, recorder, robot, pattern generator, navigator, api,
Foxglove bridge) killed with -9 mid-walk, RAILSTEP_KILLS times in turn (slow suite; default
20), with the stack at RAILSTEP_KILL_SPEED x real time (default 5, issue 16's speed): the robot
never falls, `railstep up` restarts the service, and the walk goes on to the target posted once,
from the measured robot state.

A dead pattern generator or router stops the joint commands: the robot's watchdog sets its
feet down and stands, and the pattern that takes over once it stands walks on. A dead
navigator reads the goal memory its predecessor latched when it is back; a dead robot's
successor stands where the latched view last saw it.

Each victim has served `RestartPolicy.healthy_after` (10 s) before it is killed: the supervisor's
back-off (0.05 s doubling to 5 s) is for crash loops, and a service killed every few
seconds would be measured in one. Served, not run: a warm spare's process is older than its
service (it waited), and counting its age once made the router's back-off climb to 5 s.

Printed per victim (wall s from the kill, max / median over the kills; the issue's goal is
walking on within 3 s): when `up` noticed the death, when it spawned the successor, when the
successor's imports were done (its "starting with" log line), when its liveliness token was
seen, when /health answered again, when the robot's watchdog hold (if any) ended, and when it
walked on (`walking_on`: its first progress after the kill, or the end of its last stall, a
wait for PROGRESS_M of progress longer than any of its gait's; a victim the walk does not need,
the recorder's, costs none). Walking on is the issue's figure; the phases say where its time
went. tests/kill_measure.py has the measure, tests/test_kill_metric.py checks it.
"""

from __future__ import annotations

import datetime
import math
import os
import re
import signal
import statistics
import threading
import time
from pathlib import Path

import pytest

from schemas import ROBOT_VIEW_KEY, RobotState
from services.common.bus import ZenohBus
from services.supervisor.policy import RestartPolicy
from tests.kill_measure import ARRIVED_M, PROGRESS_M, walking_on
from tests.test_stack_e2e import SERVICES, Stack, pose_error, standing_still

KILLS = int(os.environ.get("RAILSTEP_KILLS", "20"))
SPEED = float(os.environ.get("RAILSTEP_KILL_SPEED", "5"))
RESTART_BOUND_S = 10.0  # a safety net; each time is printed (the goal: 3 s)
WALK_M = 1.0  # each walk: long enough to be mid-walk at the kill, with steps left after it
PHASES = ("noticed", "spawned", "imported", "live", "healthy", "hold end", "walking on")

pytestmark = [pytest.mark.slow, pytest.mark.timeout(120 + 40 * KILLS)]


LOG_LINE = re.compile(r"^(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3}) (\S+) \w+ (.*)$")


def log_times(path: Path, after: float) -> list[tuple[float, str, str]]:
    """(wall s, logger name, message) of each stamped line of ``path`` logged after ``after``
    (wall s; the stamps are local time with ms, as services.common.process writes them)."""
    found = []
    for line in path.read_text(errors="replace").splitlines():
        match = LOG_LINE.match(line)
        if match is None:
            continue
        stamp = datetime.datetime.strptime(match[1], "%Y-%m-%d %H:%M:%S,%f").timestamp()
        if stamp >= after:
            found.append((stamp, match[2], match[3]))
    return found


class Watch:
    """What the test's own zenoh client sees: the newest robot view, whether the robot ever
    fell, when the watchdog's holds ended, and when each liveliness token appeared (wall s)."""

    def __init__(self, bus: ZenohBus) -> None:
        self.view: RobotState | None = None
        self.fell = False
        self.hold_ends: list[float] = []
        self.appeared: dict[str, list[float]] = {}
        self.track: list[tuple[float, float, float, float]] = []  # wall s, robot t, x, y
        self._holding = False
        self._lock = threading.Lock()
        bus.subscribe(ROBOT_VIEW_KEY, self._on_view)
        bus.watch_liveliness(self._on_alive)

    def _on_view(self, _key: str, view) -> None:
        with self._lock:
            self.view, self.fell = view, self.fell or view.fallen
            self.track.append((time.time(), view.t, view.base[0], view.base[1]))
            if self._holding and not view.holding:
                self.hold_ends.append(time.time())
            self._holding = view.holding

    def forget(self) -> None:
        """Drop the views seen so far (one walk's track at a time)."""
        with self._lock:
            self.track.clear()

    def _on_alive(self, service: str, alive: bool) -> None:
        if alive:
            with self._lock:
                self.appeared.setdefault(service, []).append(time.time())

    def first_after(self, times: list[float], after: float) -> float | None:
        with self._lock:
            return next((t for t in times if t >= after), None)

    def walking_on_at(
        self, goal: tuple[float, float, float], after: float, end_m: float
    ) -> tuple[float, float, float]:
        """`walking_on` of the views seen so far."""
        with self._lock:
            track = list(self.track)
        return walking_on(track, goal, after, end_m)

    def robot_time_between(self, start: float, end: float) -> float:
        """Robot s from the first view at or after wall ``start`` to the last at or before wall
        ``end``: with the wall s, the pace the stack kept (nan: no view in between)."""
        with self._lock:
            times = [t for wall, t, _, _ in self.track if start <= wall <= end]
        return times[-1] - times[0] if times else math.nan

    def distance_to(self, goal: tuple[float, float, float]) -> float:
        with self._lock:
            x, y, _, _, _, _ = self.view.base
        return math.hypot(x - goal[0], y - goal[1])


def phases(up_log: Path, watch: Watch, victim: str, killed: float) -> dict[str, float | None]:
    """Wall s from the kill to each of PHASES but the last two that happened (None: not seen)."""
    lines = log_times(up_log, killed - 0.01)
    up = [(t, m) for t, name, m in lines if name == "up" and m.startswith(victim + " ")]
    noticed = next((t for t, m in up if "exited" in m), None)
    spawned = next((t for t, m in up if "started (pid" in m), None)
    imported = next((t for t, n, m in lines if n == victim and m.startswith("starting with")), None)
    if victim == "router":
        imported = next((t for t, n, m in lines if n == "router"), None)
        live = None  # the router has no token: every other one comes back through it
    else:
        live = watch.first_after(watch.appeared.get(victim, []), killed)
    stamps = {"noticed": noticed, "spawned": spawned, "imported": imported, "live": live}
    return {k: (None if t is None else t - killed) for k, t in stamps.items()}


def summary(victim: str, kills: list[dict[str, float | None]]) -> str:
    """One line per victim: max / median of each phase over the kills (wall s from the kill)."""
    parts = []
    for phase in PHASES:
        seen = [k[phase] for k in kills if k.get(phase) is not None]
        if seen:
            parts.append(f"{phase} {max(seen):.2f}/{statistics.median(seen):.2f}")
        else:
            parts.append(f"{phase} -")
    return f"{victim} x{len(kills)} at {SPEED:g}x (max/median s after kill -9): " + ", ".join(parts)


@pytest.mark.parametrize("victim", SERVICES)
def test_a_service_killed_mid_walk_is_restarted_and_the_robot_never_falls(victim, tmp_path):
    stack = Stack(tmp_path, speed=SPEED, spares=True)
    settle_s = RestartPolicy().healthy_after + 0.5
    bus = None
    try:
        stack.wait_healthy()
        bus = ZenohBus(stack.bus_config())
        watch = Watch(bus)
        stack.wait(lambda: watch.view is not None)
        kills = []
        serving_since = time.monotonic()  # the victim serves at least since the stack is up
        for k in range(KILLS):
            old = stack.children()[victim]
            stack.wait(lambda s=serving_since: time.monotonic() - s >= settle_s)
            watch.forget()
            x, y, _, _, _, yaw = stack.state()["base"]
            sign = 1.0 if k % 2 == 0 else -1.0
            goal = (x + sign * WALK_M * math.cos(yaw), y + sign * WALK_M * math.sin(yaw), yaw)
            stack.post("/target", {"x": goal[0], "y": goal[1], "theta": goal[2]})
            stack.wait(lambda: watch.view.walking)
            os.kill(old, signal.SIGKILL)
            killed = time.time()
            stack.wait(lambda o=old: stack.children().get(victim) not in (None, o))
            serving_since = time.monotonic()  # its successor serves: the supervisor's clock
            if victim != "router":
                stack.wait(lambda t=killed: watch.first_after(watch.appeared.get(victim, []), t))
            stack.wait_healthy()
            healthy = time.time() - killed
            left = watch.distance_to(goal)
            stack.wait(
                lambda d=left, g=goal: watch.distance_to(g) <= max(d - PROGRESS_M, ARRIVED_M)
            )
            final = stack.wait(standing_still(stack))
            end_m = pose_error(final, *goal)[0]
            resumed, longest_s, stall_m = watch.walking_on_at(goal, killed, end_m)
            walking_on = resumed - killed
            # robot s the stack ran over the stall: a robot held up (a low pace) or a walk
            # that stood still (the robot's clock went on)
            robot_s = watch.robot_time_between(killed, resumed)
            timing = phases(tmp_path / "up.err", watch, victim, killed)
            hold_end = watch.first_after(watch.hold_ends, killed)
            timing.update(
                healthy=healthy,
                **{"hold end": None if hold_end is None else hold_end - killed},
                **{"walking on": walking_on},
            )
            kills.append(timing)
            print(
                f"{victim} kill {k + 1}: "
                + ", ".join(f"{p} {timing[p]:.2f}" for p in PHASES if timing.get(p) is not None)
                + f" (longest wait for {PROGRESS_M:g} m of progress {longest_s:.2f} robot s, "
                f"from {stall_m:.2f} m of the goal, which it stopped {end_m:.2f} m from; "
                f"robot s kill to walking on: {robot_s:.2f})"
            )
            assert not watch.fell, final
            assert pose_error(final, *goal)[0] <= ARRIVED_M, (final, goal)
        print(summary(victim, kills))
        assert max(k["healthy"] for k in kills) < RESTART_BOUND_S
    finally:
        if bus is not None:
            bus.close()
        if stack.process.poll() is None:
            stack.stop()
