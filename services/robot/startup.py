"""Opening the bus without making the process deaf to SIGINT/SIGTERM.

A zenoh client whose router is not up yet blocks in `zenoh.open` (connect timeout -1), inside
native code where Python never runs a signal handler. Opening on a helper thread keeps the main
thread in Python, waiting on `stop`, so a signal still ends the process at once.
"""

from __future__ import annotations

import argparse
import threading

from services.common.bus import ZenohBus

POLL_S = 0.05  # how often the main thread looks at `stop` while the session opens (s)


def open_bus(args: argparse.Namespace, stop: threading.Event) -> ZenohBus | None:
    """`ZenohBus.from_args(args)`, or None if `stop` is set first; its errors are re-raised."""
    done = threading.Event()
    box: dict[str, object] = {}

    def opener() -> None:
        try:
            box["bus"] = ZenohBus.from_args(args)
        except BaseException as error:  # handed to the main thread
            box["error"] = error
        finally:
            done.set()

    # Daemon: if we give up waiting, a session still opening must not hold the exit.
    threading.Thread(target=opener, name="robot-bus-open", daemon=True).start()
    while not done.wait(POLL_S):
        if stop.is_set():
            return None
    if "error" in box:
        raise box["error"]  # type: ignore[misc]
    return box["bus"]  # type: ignore[return-value]
