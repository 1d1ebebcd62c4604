"""The operator's dead-man signal: Heartbeats at HEARTBEAT_RATE_HZ while the operator is alive.

Shared by the keyboard and the joystick operator. The sender beats only while its owner
says it is healthy (its main loop keeps turning): a hung operator is a lost operator, and
the navigator stops the robot after HEARTBEAT_TIMEOUT_S of silence.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

from schemas import HEARTBEAT_KEY, HEARTBEAT_PERIOD_S, Heartbeat
from services.common.bus import Bus
from services.common.errors import BusError

logger = logging.getLogger("railstep.operator")


def heartbeat(seq: int, t: float, source: str) -> Heartbeat:
    """The ``seq``-th heartbeat, stamped ``t`` (s, sender clock)."""
    return Heartbeat(t=t, source=source, seq=seq)


class HeartbeatSender:
    """Publishes Heartbeats at HEARTBEAT_RATE_HZ on its own thread while ``healthy()``."""

    def __init__(self, bus: Bus, source: str, healthy: Callable[[], bool]) -> None:
        self._bus = bus
        self._source = source
        self._healthy = healthy
        self._stopped = threading.Event()
        self._thread = threading.Thread(target=self._run, name="operator-heartbeat", daemon=True)
        self.seq = 0

    def start(self) -> None:
        """Start beating (the first beat goes out at once)."""
        self._thread.start()

    def stop(self) -> None:
        """Stop beating and wait for the thread to end."""
        self._stopped.set()
        if self._thread.is_alive():
            self._thread.join()

    def _run(self) -> None:
        next_beat = time.monotonic()
        while not self._stopped.wait(max(0.0, next_beat - time.monotonic())):
            # A stuck main loop no longer reads keys: let the navigator time us out.
            if self._healthy():
                try:
                    self._bus.publish(HEARTBEAT_KEY, heartbeat(self.seq, time.time(), self._source))
                    self.seq += 1
                except BusError as error:
                    logger.warning("heartbeat not sent: %s", error)
            next_beat += HEARTBEAT_PERIOD_S
            # After a stall (suspended process, slow bus) resume the rhythm, don't burst.
            next_beat = max(next_beat, time.monotonic() - HEARTBEAT_PERIOD_S)
