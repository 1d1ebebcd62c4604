"""Waiting in a test without a timed assertion: poll a condition, or collect messages and
wait for enough, up to a safety net."""

import threading
import time
from collections.abc import Callable

from schemas.messages import Message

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


class Inbox:
    """Collects (key, message) pairs from any thread."""

    def __init__(self) -> None:
        self.items: list[tuple[str, Message]] = []
        self._changed = threading.Condition()

    def __call__(self, key: str, message: Message) -> None:
        with self._changed:
            self.items.append((key, message))
            self._changed.notify_all()

    def wait_for(self, predicate: Callable[[list[tuple[str, Message]]], bool]) -> bool:
        """Wait until ``predicate(items)`` holds; False if not within PATIENCE_S."""
        with self._changed:
            return self._changed.wait_for(lambda: predicate(self.items), PATIENCE_S)

    def wait_count(self, count: int) -> bool:
        """Wait until ``count`` messages came; False if not within PATIENCE_S."""
        return self.wait_for(lambda items: len(items) >= count)

    def messages(self) -> list[Message]:
        """The messages so far, oldest first, without their keys."""
        with self._changed:
            return [message for _, message in self.items]
