"""Whether a replay's messages got through: what it sent, checked against what came back.

A zenoh session closed while the router still reads what it sent loses that tail (seen: up to a
tenth of 30,000 robot states replayed as fast as possible), and congestion control may drop
periodic streams. So a replay also listens to its own tree on a second session, through the
router, and ends only once it has heard back the LAST message it sent: the router takes a
link's messages in order, so by then it has taken every one (with congestion control set to
block, none is dropped on the way). The first few may be sent before the second session's
subscription reached the router: they are counted as not heard, not waited for. Pure: the
caller feeds it both sides.
"""

from __future__ import annotations

import threading
from collections import Counter


class DeliveryWatch:
    """Counts messages sent against the same messages heard back.

    Messages are matched by canonical key and payload, so other traffic on the tree is ignored.
    Thread-safe: ``heard`` is a bus callback."""

    def __init__(self) -> None:
        self._pending: Counter[tuple[str, bytes]] = Counter()
        self._last: tuple[str, bytes] | None = None
        self._changed = threading.Condition()
        self.sent_count = 0
        self.heard_count = 0

    def sent(self, key: str, payload: bytes) -> None:
        """Note one message put on canonical ``key``."""
        item = (key, bytes(payload))
        with self._changed:
            self._pending[item] += 1
            self._last = item
            self.sent_count += 1

    def heard(self, key: str, payload: bytes) -> None:
        """Note one message heard on canonical ``key``; one not sent by us is ignored."""
        item = (key, bytes(payload))
        with self._changed:
            if self._pending.get(item, 0) <= 0:
                return
            self._pending[item] -= 1
            if self._pending[item] == 0:
                del self._pending[item]
            self.heard_count += 1
            if item == self._last and item not in self._pending:
                self._changed.notify_all()

    @property
    def missing(self) -> int:
        """Messages sent and not (yet) heard back."""
        with self._changed:
            return self.sent_count - self.heard_count

    def wait_last_heard(self, timeout_s: float) -> bool:
        """Block until the last message sent (every copy of it) was heard back; True at once
        if nothing was sent, False after ``timeout_s``."""
        with self._changed:
            return self._changed.wait_for(
                lambda: self._last is None or self._last not in self._pending, timeout_s
            )
