"""What a bus hands back for each thing it declares: closing it undeclares that thing."""

import logging
import threading
from collections.abc import Callable

import zenoh

from services.common.closing import Closing

logger = logging.getLogger("railstep.bus")


class Subscription(Closing):
    """A declared subscriber, token or watcher; ``close()`` undeclares it (idempotent)."""


class Undeclarer(Subscription):
    """Closes a zenoh entity once, however often close() is called; ``on_close`` runs after."""

    def __init__(self, undeclare: Callable[[], None], on_close: Callable[[], None]) -> None:
        self._undeclare: Callable[[], None] | None = undeclare
        self._on_close = on_close
        self._lock = threading.Lock()

    def close(self) -> None:
        """Undeclare the zenoh entity once."""
        with self._lock:
            undeclare, self._undeclare = self._undeclare, None
        if undeclare is None:
            return
        try:
            undeclare()
        except zenoh.ZError as error:  # the session may already be closed
            logger.debug("undeclare after session close: %s", error)
        self._on_close()


class SubscriptionPair(Subscription):
    """Two entities closed as one, first then second."""

    def __init__(self, first: Subscription, second: Subscription) -> None:
        self._first, self._second = first, second

    def close(self) -> None:
        """Close both parts."""
        self._first.close()
        self._second.close()
