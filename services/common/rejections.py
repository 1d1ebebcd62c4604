"""Rate-limited logging of rejected bus messages: one line per key per period, with a count.

A malformed or oversized message is dropped where it is received (``services.common.bus``,
the recorder's decoder). Logging each one let a flood of them flood the logs too: every
warning is republished on ``railstep/log/<service>`` and recorded, so 100 malformed puts made
~370 log lines across the stack. Here the first rejection on a key is logged at once; the
ones that follow within ``period_s`` are only counted, and the next rejection after that
logs one line with the count of those it stood for. Pure bookkeeping: no threads, no timers,
the clock is injected.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

# One line per key at most this often (s): a few lines a minute under a sustained flood.
REJECTION_LOG_PERIOD_S = 10.0
# Keys tracked one by one; rejections on further keys share one entry, so a flood on
# ever-new keys (railstep/** is subscribed whole by some) cannot grow this table.
MAX_TRACKED_KEYS = 64
OTHER_KEYS = "<other keys>"


@dataclass
class _KeyEntry:
    logged_at: float  # clock reading of this key's last line (s)
    unlogged: int = 0  # rejections counted since that line


class RejectionLog:
    """Logs dropped messages on ``logger`` at WARNING, one line per key per ``period_s``.

    Each line starts ``dropped message on <key>: <reason>``; a line after a quiet spell adds
    how many more were dropped on that key since the previous line. Thread-safe: zenoh
    delivers on several threads at once.
    """

    def __init__(
        self,
        logger: logging.Logger,
        *,
        period_s: float = REJECTION_LOG_PERIOD_S,
        clock: Callable[[], float] = time.monotonic,
        max_keys: int = MAX_TRACKED_KEYS,
    ) -> None:
        self._logger = logger
        self._period_s = period_s
        self._clock = clock
        self._max_keys = max_keys
        self._entries: dict[str, _KeyEntry] = {}
        self._lock = threading.Lock()
        self.rejected = 0  # every rejection, logged or counted

    def reject(self, key: str, reason: str) -> None:
        """Count one message dropped on wire ``key`` for ``reason``; log it if due."""
        now = self._clock()
        with self._lock:
            self.rejected += 1
            slot = key
            if key not in self._entries and len(self._entries) >= self._max_keys:
                slot = OTHER_KEYS
            entry = self._entries.get(slot)
            if entry is not None and now - entry.logged_at < self._period_s:
                entry.unlogged += 1
                return
            earlier = entry.unlogged if entry is not None else 0
            self._entries[slot] = _KeyEntry(logged_at=now)
        if earlier:
            self._logger.warning(
                "dropped message on %s: %s (and %d more on this key since the last line)",
                key,
                reason,
                earlier,
            )
        else:
            self._logger.warning(
                "dropped message on %s: %s (more on this key: one line per %g s, counted)",
                key,
                reason,
                self._period_s,
            )
