"""What every railstep process shell does the same way: logging, signals, the bus, liveliness.

A service's `run(args)` is then: `with ServiceProcess("navigator", args) as proc:` wire its
callbacks to `proc.bus`, loop `while proc.running:`; SIGINT/SIGTERM end the loop, the `with`
closes the bus before the interpreter ends: every subscription undeclared, the bus's own
threads joined, the zenoh session closed (a zenoh callback thread left open would hang the
exit; a thread still in zenoh's native code when the interpreter finalizes aborts it). A
service whose loop is not `proc.running` (uvicorn's) hooks it with `on_stop`.
"""

from __future__ import annotations

import argparse
import faulthandler
import logging
import signal
import sys
import threading
import time
from collections.abc import Callable
from typing import Self

from services.common.bus import Bus, InMemoryBus, Subscription, ZenohBus
from services.common.bus_log import BusLogHandler
from services.common.cli import LogLevelError, log_level
from services.common.errors import OpenCancelled
from services.common.signal_relay import SignalRelay

STOP_DUMP_S = 8.0  # s after SIGINT/SIGTERM a service still running dumps its threads' stacks


def configure_logging(service: str, args: argparse.Namespace | None = None) -> logging.Logger:
    """Log to stderr, each line stamped and named by ``service``, at the level ``args`` ask
    for (``-v``/``-q``, else RAILSTEP_LOG_LEVEL, else info); the logger ``railstep.<service>``.

    A RAILSTEP_LOG_LEVEL that names no level is reported and info used: the ``railstep``
    command refuses it before any service starts."""
    try:
        level, problem = log_level(args or argparse.Namespace()), None
    except LogLevelError as error:
        level, problem = logging.INFO, error
    logging.basicConfig(
        level=level,
        format=f"%(asctime)s {service} %(levelname)s %(message)s",
        stream=sys.stderr,
        force=True,
    )
    log = logging.getLogger(f"railstep.{service}")
    if problem is not None:
        log.warning("%s; logging at info", problem)
    return log


class ServiceProcess:
    """One service process: its one bus, its liveliness token, its stop flag.

    A stop asked while the bus is still opening (a client waiting for its router) abandons the
    opening: the service then runs on a stand-in bus that reaches nobody, with `running`
    already False and `opened` False, so its loop ends at once and it exits 0.
    """

    def __init__(
        self,
        service: str,
        args: argparse.Namespace,
        bus: Bus | None = None,
        *,
        announce: bool = True,
        stop: threading.Event | None = None,
        log_clock: Callable[[], float] = time.time,
        bus_log_level: int = logging.WARNING,
    ) -> None:
        """``announce=False``: the liveliness token waits for ``announce()``, for a service
        whose token must mean "subscribed and ready" (others react to its appearing).
        ``stop``: an event that stops the service when set (for a service run on a thread of
        a test; signals are trapped only on the main thread). Log records from
        ``bus_log_level`` up go to ``railstep/log/<service>`` stamped by ``log_clock`` (s:
        wall time by default, the robot's simulated time for the robot)."""
        self.service = service
        self._announce_on_enter = announce
        self._token: Subscription | None = None
        self.log = configure_logging(service, args)
        self._args = args
        self._bus = bus
        self._stop = stop if stop is not None else threading.Event()
        self._on_stop: list[Callable[[], None]] = []
        self._handler: BusLogHandler | None = None
        self._log_clock = log_clock
        self._bus_log_level = bus_log_level
        self._signals = SignalRelay(self._on_signal)
        self.opened = False  # the real bus opened (False: stopped before it did)
        self._signal: int | None = None  # the signal that asked the stop, logged at exit
        # Trapped from here, not from __enter__: a stop during the service's own setup
        # between the two (the robot's backend) must end it cleanly, not kill it.
        if threading.current_thread() is threading.main_thread():  # only there can Python trap
            self._signals.install()

    @property
    def bus(self) -> Bus:
        """The process's one bus (inside the `with` block only)."""
        assert self._bus is not None, "use ServiceProcess in a with block"
        return self._bus

    @property
    def running(self) -> bool:
        """No stop asked yet."""
        return not self._stop.is_set()

    def wait(self, seconds: float) -> bool:
        """Sleep up to `seconds`; True when asked to stop meanwhile."""
        return self._stop.wait(seconds)

    def announce(self) -> None:
        """Declare the liveliness token (once)."""
        if self._token is None:
            self._token = self.bus.declare_liveliness(self.service)

    def stop(self, *_: object) -> None:
        """Ask the service to stop (what SIGINT/SIGTERM do); runs the `on_stop` hooks."""
        self._stop.set()
        for hook in list(self._on_stop):
            hook()

    def on_stop(self, hook: Callable[[], None]) -> None:
        """Call `hook()` when a stop is asked (at once if one already was): for a loop that
        does not watch `running`. Runs on the signal relay's thread (services.common.
        signal_relay) or the caller's: keep it to setting a flag."""
        self._on_stop.append(hook)
        if self._stop.is_set():
            hook()

    def __enter__(self) -> Self:
        self.log.info("starting with %s", _printable(self._args))
        if self._bus is None:
            try:
                self._bus = ZenohBus.from_args(self._args, cancelled=self._stop.is_set)
            except OpenCancelled:
                self.log.info("stopped before the bus opened")
                self._bus = InMemoryBus()  # reaches nobody: the loop ends before it is used
                return self
        self.opened = True
        if self._announce_on_enter:
            self.announce()
        self._handler = BusLogHandler(
            self._bus, self.service, clock=self._log_clock, level=self._bus_log_level
        )
        logging.getLogger("railstep").addHandler(self._handler)
        return self

    def __exit__(self, *_exc: object) -> None:
        if self._signal is not None:
            self.log.info("%s: stopping", signal.Signals(self._signal).name)
        if self._handler is not None:
            logging.getLogger("railstep").removeHandler(self._handler)
        if self._token is not None:
            self._token.close()
        self.bus.close()  # joins the bus's threads and closes the zenoh session
        self._signals.restore()  # nothing to put back if it was never installed
        faulthandler.cancel_dump_traceback_later()
        self.log.info("stopped")

    def _on_signal(self, signum: int) -> None:
        # On the relay's thread, not in the handler: the stop's Event.set takes a lock the
        # main thread may hold (inside Event.wait). No logging still: a record the bus
        # forwards would wait for the bus's publisher lock while the main thread publishes.
        self._signal = signum
        self.stop()
        # A service still here STOP_DUMP_S later is stuck: every thread's stack goes to
        # stderr (its log), to show where (C-level, safe in a handler; cancelled at exit).
        faulthandler.dump_traceback_later(STOP_DUMP_S, exit=False)


def _printable(args: argparse.Namespace) -> str:
    return ", ".join(f"{k}={v}" for k, v in sorted(vars(args).items()) if not k.startswith("_"))
