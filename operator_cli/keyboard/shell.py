"""The thin shell around the core: terminal, bus, heartbeat thread, signals.

One thread (the caller's) owns the core: bus callbacks only queue what they received and
wake the main loop through a pipe, so the core never sees two threads. The heartbeat
thread beats only while the main loop keeps turning: a hung operator is a lost operator.
The loop also wakes when the core has something due (a held key's repeat or release).
However it ends it sends a stop: q / Ctrl-C key (exit 0), SIGINT/SIGTERM (128+signal), the
terminal hanging up (SIGHUP, EOF or EIO: exit 0, no traceback).
"""

from __future__ import annotations

import contextlib
import logging
import os
import queue
import select
import signal
import threading
import time
from collections.abc import Callable
from types import FrameType

from operator_cli.heartbeat import HeartbeatSender
from operator_cli.keyboard.core import OperatorView, Reaction
from operator_cli.keyboard.decoding import KeyDecoder
from operator_cli.keyboard.screen import render
from operator_cli.keyboard.terminal import RawTerminal
from schemas import (
    HEARTBEAT_TIMEOUT_S,
    LOG_KEY_EXPR,
    ROBOT_VIEW_KEY,
    STOP_KEY,
    TARGET_KEY,
    LogRecord,
    RobotState,
    StopCommand,
    Target,
)
from schemas.messages import Message
from services.common.bus import Bus, Subscription
from services.common.bus_log import BusLogHandler
from services.common.errors import BusError

logger = logging.getLogger("railstep.operator")

# How long the loop sleeps between repaints when nothing happens (s): keeps the services
# list and the staleness of the robot state fresh, and bounds the heartbeat watchdog.
IDLE_TICK_S = 0.1
# Shortest time between two repaints not caused by a key (s): the robot state comes at 100 Hz.
REPAINT_PERIOD_S = 0.05
# After a lone ESC, how long to wait for the rest of an arrow key's sequence (s).
ESCAPE_WAIT_S = 0.05
# Signals that end the program; SIGWINCH only repaints. SIGHUP is the terminal hanging up:
# nobody is at the keys any more, which is an ordinary end (exit 0), like EOF.
QUIT_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
HANG_UP_NOTICE = "terminal hung up: stop sent, quit"

Event = tuple[str, object, float]


class _QueueLogHandler(logging.Handler):
    """Shows warnings on the status line: the terminal itself belongs to the screen."""

    def __init__(self, push: Callable[[str, object], None]) -> None:
        super().__init__(logging.WARNING)
        self._push = push

    def emit(self, record: logging.LogRecord) -> None:
        """Queue ``record`` for the main loop's status line."""
        try:
            self._push("log", f"{record.levelname.lower()}: {record.getMessage()}")
        except Exception:  # a log line must never take the operator down
            self.handleError(record)


class OperatorShell:
    """Runs the operator on ``bus`` in the terminal on ``in_fd``/``out_fd`` until it quits."""

    def __init__(self, bus: Bus, core: OperatorView, in_fd: int = 0, out_fd: int = 1) -> None:
        self.bus = bus
        self.core = core
        self.in_fd = in_fd
        self.out_fd = out_fd
        self._events: queue.SimpleQueue[Event] = queue.SimpleQueue()
        self._wake_r, self._wake_w = os.pipe()
        self._wake_lock = threading.Lock()
        os.set_blocking(self._wake_w, False)
        os.set_blocking(self._wake_r, False)
        self._signal: int | None = None
        self._resized = False
        self._loop_turned_at = time.monotonic()

    # -- called from other threads --------------------------------------------------------
    def _push(self, kind: str, payload: object) -> None:
        self._events.put((kind, payload, time.monotonic()))
        self._wake()

    def _wake(self) -> None:
        # Under the lock: once run() closed the pipe, its fd number may belong to another file.
        with self._wake_lock:
            if self._wake_w >= 0:
                self._write_wake()

    def _write_wake(self) -> None:
        # A full pipe means the loop is already due to wake.
        with contextlib.suppress(OSError):
            os.write(self._wake_w, b"x")

    def _on_message(self, key: str, message: Message) -> None:
        self._push(key, message)

    def _on_signal(self, signum: int, _frame: FrameType | None) -> None:
        if signum == signal.SIGWINCH:
            self._resized = True
        else:
            self._signal = signum
        # Not _wake(): the handler runs on the main thread, which may hold the lock. The main
        # thread is also the one that closes the pipe, so it cannot be closed under us.
        if self._wake_w >= 0:
            self._write_wake()

    def _healthy(self) -> bool:
        return time.monotonic() - self._loop_turned_at < HEARTBEAT_TIMEOUT_S

    # -- main thread ----------------------------------------------------------------------
    def run(self) -> int:
        """Serve the keyboard until q, Ctrl-C or a signal; the exit status (0, or 128+signal)."""
        watched = (*QUIT_SIGNALS, signal.SIGWINCH)
        handlers = {sig: signal.signal(sig, self._on_signal) for sig in watched}
        # Warnings go to the status line and to railstep/log/operator, never to the terminal.
        log_handler = _QueueLogHandler(self._push)
        bus_log_handler = BusLogHandler(self.bus, self.core.source, level=logging.WARNING)
        root = logging.getLogger()
        # The terminal belongs to the screen: handlers writing to it (basicConfig's) step aside.
        displaced = list(root.handlers)
        for handler in displaced:
            root.removeHandler(handler)
        root.addHandler(log_handler)
        root.addHandler(bus_log_handler)
        entities: list[Subscription] = []
        beat = HeartbeatSender(self.bus, self.core.source, self._healthy)
        try:
            robot = self.bus.subscribe(ROBOT_VIEW_KEY, self._on_message, latest_only=True)
            entities.append(robot)
            entities.append(self.bus.subscribe(TARGET_KEY, self._on_message))
            entities.append(self.bus.subscribe(STOP_KEY, self._on_message))
            entities.append(self.bus.subscribe(LOG_KEY_EXPR, self._on_message))
            entities.append(self.bus.watch_liveliness(lambda _s, _a: self._wake()))
            entities.append(self.bus.declare_liveliness(self.core.source))
            beat.start()
            with RawTerminal(self.in_fd, self.out_fd) as terminal:
                status = self._loop(terminal)
        finally:
            beat.stop()
            for entity in reversed(entities):
                entity.close()
            root.removeHandler(bus_log_handler)
            root.removeHandler(log_handler)
            for handler in displaced:
                root.addHandler(handler)
            for sig, previous in handlers.items():
                signal.signal(sig, previous)
            with self._wake_lock:
                os.close(self._wake_r)
                os.close(self._wake_w)
                self._wake_r = self._wake_w = -1
        with contextlib.suppress(OSError):  # a hung-up terminal takes no goodbye
            os.write(self.out_fd, f"railstep operator: {self.core.notice}\n".encode())
        return status

    def _loop(self, terminal: RawTerminal) -> int:
        decoder = KeyDecoder()
        self._apply_events()
        try:
            terminal.show(render(self.core, time.monotonic()))
        except OSError:
            return self._hang_up()
        painted_at = time.monotonic()
        while True:
            timeout = ESCAPE_WAIT_S if decoder.pending else IDLE_TICK_S
            due = self.core.due_at()
            if due is not None:
                timeout = max(0.0, min(timeout, due - time.monotonic()))
            ready, _, _ = select.select([self.in_fd, self._wake_r], [], [], timeout)
            now = self._loop_turned_at = time.monotonic()
            if self._wake_r in ready:
                self._drain_wake_pipe()
            # What the bus said first: a key acts on the latest robot state and target.
            self._apply_events()
            if self._signal is not None:
                if self._signal == signal.SIGHUP:
                    return self._hang_up()
                self._react(self.core.quit(time.time()))
                self.core.notice = f"quit on {signal.Signals(self._signal).name}"
                return 128 + self._signal
            if self.in_fd in ready:
                data = terminal.read()
                if not data:  # EOF or EIO: the terminal is gone, nobody is at the keys
                    return self._hang_up()
                tokens = decoder.feed(data)
            else:
                tokens = decoder.flush() if decoder.pending else []
            for token in tokens:
                if self._react(self.core.press(token, time.time(), now)):
                    return 0
            self._react(self.core.tick(time.time(), now))
            if tokens or self._resized or now - painted_at >= REPAINT_PERIOD_S:
                try:
                    terminal.show(render(self.core, now), force=self._resized)
                except OSError:  # EIO: hung up between the read and the paint
                    return self._hang_up()
                painted_at, self._resized = now, False

    def _hang_up(self) -> int:
        """The terminal went away: stop the robot and end normally (exit status 0)."""
        self._react(self.core.quit(time.time(), "operator terminal hung up"))
        self.core.notice = HANG_UP_NOTICE
        return 0

    def _react(self, reaction: Reaction) -> bool:
        """Publish what the core asked for; True when it asked to quit."""
        for key, message in reaction.messages:
            try:
                self.bus.publish(key, message)
            except BusError as error:
                self.core.notice = f"NOT SENT ({error})"
        return reaction.quit

    def _apply_events(self) -> None:
        self.core.on_alive(self.bus.alive_services())
        while True:
            try:
                kind, payload, received_at = self._events.get_nowait()
            except queue.Empty:
                return
            if kind == ROBOT_VIEW_KEY and isinstance(payload, RobotState):
                self.core.on_robot_state(payload, received_at)
            elif kind == TARGET_KEY and isinstance(payload, Target):
                self.core.on_target(payload)
            elif kind == STOP_KEY and isinstance(payload, StopCommand):
                self.core.on_stop(payload)
            elif isinstance(payload, LogRecord):
                self.core.on_log(payload)
            elif kind == "log":
                self.core.notice = str(payload)

    def _drain_wake_pipe(self) -> None:
        with contextlib.suppress(BlockingIOError):
            while os.read(self._wake_r, 4096):
                pass
