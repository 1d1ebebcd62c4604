"""Helpers shared by the bus tests: free ports, an inbox that waits, bus factories."""

import socket
import threading
import time
from collections.abc import Callable

from schemas.messages import Message

# A safety net for a broken build, not a performance claim: a healthy loopback answers in ms.
PATIENCE_S = 15.0


def free_tcp_endpoint() -> str:
    """A zenoh endpoint on a loopback port that was free a moment ago."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    return f"tcp/127.0.0.1:{port}"


def wait_until(condition: Callable[[], bool], timeout_s: float = PATIENCE_S) -> bool:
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
        with self._changed:
            return self._changed.wait_for(lambda: predicate(self.items), PATIENCE_S)

    def wait_count(self, count: int) -> bool:
        return self.wait_for(lambda items: len(items) >= count)

    def messages(self) -> list[Message]:
        with self._changed:
            return [message for _, message in self.items]
