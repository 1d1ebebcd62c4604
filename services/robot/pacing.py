"""Small helpers of the robot shell: the latest-command slot and the real-time pacer.

The pacer reads no clock (the shell passes wall time in); the slot notes when commands arrive.
"""

from __future__ import annotations

import threading
import time

from schemas import JointCommand


class LatestSlot:
    """Keeps only the newest JointCommand from the bus thread until the loop takes it."""

    def __init__(self) -> None:
        self._lock = threading.Condition()
        self._cmd: JointCommand | None = None
        self._newest_t = -1.0
        self.last_arrival = -float("inf")  # wall s (monotonic) of the last command
        self.received = 0
        self.superseded = 0  # overwritten before a tick took them

    def put(self, _key: str, cmd: JointCommand) -> None:
        """Bus callback: keep ``cmd`` as the newest command (superseding an untaken one), note its
        arrival time and wake a waiting loop."""
        with self._lock:
            self.received += 1
            if self._cmd is not None:
                self.superseded += 1
            self._cmd = cmd
            self._newest_t = max(self._newest_t, cmd.t)
            self.last_arrival = time.monotonic()
            self._lock.notify_all()

    def controller_live(self, within: float = 0.5) -> bool:
        """A command arrived in the last `within` wall s: someone answers our states."""
        return time.monotonic() - self.last_arrival < within

    def wait_for_answer(self, state_t: float, timeout: float) -> bool:
        """Wait up to `timeout` wall s for a command stamped at or after `state_t` (the robot
        time of the state it answers); True when one came."""
        with self._lock:
            return self._lock.wait_for(lambda: self._newest_t >= state_t - 1e-9, timeout)

    def take(self) -> JointCommand | None:
        """The newest command not yet taken, or None; the slot is left empty."""
        with self._lock:
            cmd, self._cmd = self._cmd, None
            return cmd


class Pacer:
    """How long to sleep so that simulated time = speed x wall time since the start.

    speed 0 means as fast as possible. When the loop falls more than `max_lag` s of wall time
    behind (a slow tick, a debugger), the schedule restarts from now instead of sprinting to
    catch up; `overruns` counts those restarts.
    """

    def __init__(self, speed: float, max_lag: float = 0.1) -> None:
        if speed < 0:
            raise ValueError(f"speed must be >= 0, got {speed}")
        self.speed = speed
        self.max_lag = max_lag
        self.overruns = 0
        self._anchor: tuple[float, float] | None = None  # (sim s, wall s)

    def delay(self, sim_t: float, wall_now: float) -> float:
        """Seconds to wait before simulating past `sim_t` (0 when late or unpaced)."""
        if self.speed == 0:
            return 0.0
        if self._anchor is None:
            self._anchor = (sim_t, wall_now)
        sim0, wall0 = self._anchor
        due = wall0 + (sim_t - sim0) / self.speed
        if wall_now - due > self.max_lag:
            self.overruns += 1
            self._anchor = (sim_t, wall_now)
            return 0.0
        return max(0.0, due - wall_now)
