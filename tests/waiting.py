"""Waiting for a condition in a test without a timed assertion: poll it up to a safety net."""

import time
from collections.abc import Callable

# A safety net for a broken build, not a performance claim: a healthy loopback answers in ms.
PATIENCE_S = 15.0


def wait_until(condition: Callable[[], bool], timeout_s: float = PATIENCE_S) -> bool:
    """Poll ``condition`` every 5 ms until it holds or ``timeout_s`` (s) passed; its last
    value."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.005)
    return condition()
