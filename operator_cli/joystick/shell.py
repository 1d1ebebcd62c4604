"""The joystick operator's thin shell: the device, the bus, the heartbeat, signals.

Reads js_event records from the device (a FIFO works the same), hands them to the pure
JoystickCore and publishes what it returns. Ends with a StopCommand however it ends: the
device closing (EOF: exit 0), the device failing (unplugged, ENODEV: exit 1), or a signal
(SIGINT/SIGTERM: 128+signal; SIGHUP, the terminal hanging up: 0).
"""

from __future__ import annotations

import logging
import os
import select
import signal
import time
from types import FrameType

from operator_cli.heartbeat import HeartbeatSender
from operator_cli.joystick.events import EventDecoder
from operator_cli.joystick.mapping import JoystickCore
from schemas import HEARTBEAT_TIMEOUT_S
from schemas.messages import Message
from services.common.bus import Bus
from services.common.errors import BusError

logger = logging.getLogger("railstep.operator")

IDLE_TICK_S = 0.1
"""Longest sleep of the loop (s): signals and the heartbeat's health are seen this fast."""
READ_SIZE = 64 * 8
"""Bytes read at once: up to 64 events."""
QUIT_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class JoystickShell:
    """Runs ``core`` on the joystick open on ``fd`` and on ``bus`` until it ends."""

    def __init__(self, bus: Bus, core: JoystickCore, fd: int, service: str) -> None:
        self.bus = bus
        self.core = core
        self.fd = fd
        self.service = service
        self._signal: int | None = None
        self._loop_turned_at = time.monotonic()

    def _on_signal(self, signum: int, _frame: FrameType | None) -> None:
        self._signal = signum

    def _healthy(self) -> bool:
        return time.monotonic() - self._loop_turned_at < HEARTBEAT_TIMEOUT_S

    def run(self) -> int:
        """Serve the joystick; the exit status (0, 1 when the device failed, 128+signal)."""
        handlers = {sig: signal.signal(sig, self._on_signal) for sig in QUIT_SIGNALS}
        beat = HeartbeatSender(self.bus, self.service, self._healthy)
        token = self.bus.declare_liveliness(self.service)
        try:
            beat.start()
            status, reason = self._loop()
            self._publish(self.core.stop(time.time(), reason))
        finally:
            beat.stop()
            token.close()
            for sig, previous in handlers.items():
                signal.signal(sig, previous)
        logger.info("stop sent (%s)", reason)
        return status

    def _loop(self) -> tuple[int, str]:
        decoder = EventDecoder()
        while True:
            timeout = IDLE_TICK_S
            due = self.core.due_at()
            if due is not None:
                timeout = max(0.0, min(timeout, due - time.monotonic()))
            try:
                ready, _, _ = select.select([self.fd], [], [], timeout)
                data = os.read(self.fd, READ_SIZE) if ready else None
            except OSError as error:  # ENODEV: unplugged
                logger.error("joystick failed: %s", error)
                return 1, f"joystick failed: {error.strerror}"
            now = self._loop_turned_at = time.monotonic()
            if self._signal is not None:
                name = signal.Signals(self._signal).name
                return (
                    0 if self._signal == signal.SIGHUP else 128 + self._signal
                ), f"quit on {name}"
            if data == b"":
                return 0, "joystick closed"
            for event in decoder.feed(data or b""):
                self._publish(self.core.on_event(event, time.time(), now))
            self._publish(self.core.tick(time.time(), now))

    def _publish(self, messages: list[tuple[str, Message]]) -> None:
        for key, message in messages:
            try:
                self.bus.publish(key, message)
            except BusError as error:
                logger.warning("not sent (%s): %s", key, error)
