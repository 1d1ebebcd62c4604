"""SIGINT/SIGTERM turned into a call on a thread of their own: `SignalRelay`.

Why: a Python signal handler runs on the main thread between two bytecodes, perhaps while that
thread holds a lock. `threading.Event.wait` holds its condition's lock on the way in and out
of its wait, and `Event.set` takes that lock: a handler that sets an Event the main thread is
waiting on deadlocks the process for good. A router stopped by SIGTERM hung so, its main
thread blocked in `Event.set` called from inside its own `Event.wait` (3 stops in ~100;
py-spy showed the frame). So the handler only writes the signal's number into a pipe (no
Python lock taken); a daemon thread reads it and makes the call, off the main thread, where
waiting for a lock the main thread holds for a moment is harmless.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Callable, Sequence
from types import FrameType

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class SignalRelay:
    """Calls ``on_signal(signum)`` on its own thread for each of ``signals`` received, once
    `install`-ed (from the main thread, the only one Python delivers signals to) and until
    `restore`."""

    def __init__(
        self, on_signal: Callable[[int], None], signals: Sequence[int] = STOP_SIGNALS
    ) -> None:
        self._on_signal = on_signal
        self._signals = tuple(signals)
        self._previous: dict[int, object] = {}
        self._read_fd, self._write_fd = -1, -1
        self._thread: threading.Thread | None = None

    def install(self) -> None:
        """Trap the signals (the previous handlers kept for `restore`) and start the relay."""
        self._read_fd, self._write_fd = os.pipe()
        os.set_blocking(self._write_fd, False)  # the handler must never block
        self._thread = threading.Thread(target=self._relay, name="signal-relay", daemon=True)
        self._thread.start()
        for sig in self._signals:
            self._previous[sig] = signal.signal(sig, self._handle)

    def restore(self) -> None:
        """Put the previous handlers back and end the relay thread (nothing if not installed)."""
        for sig, previous in self._previous.items():
            signal.signal(sig, previous)  # type: ignore[arg-type]
        self._previous.clear()
        if self._write_fd >= 0:
            os.close(self._write_fd)  # the relay reads the end of the pipe and returns
            self._write_fd = -1
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None

    def _handle(self, signum: int, _frame: FrameType | None) -> None:
        with contextlib.suppress(OSError):  # a full pipe: signals enough are on their way
            os.write(self._write_fd, bytes([signum]))

    def _relay(self) -> None:
        try:
            while received := os.read(self._read_fd, 64):
                for signum in received:
                    self._on_signal(signum)
        finally:
            os.close(self._read_fd)
