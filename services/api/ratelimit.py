"""Per-client token buckets: how many commands one client may send, and how fast.

A bucket holds up to ``burst`` tokens and refills at ``rate_per_s``; each request takes one.
Buckets are keyed by (client, bucket name) so that a flood of targets never uses up the
budget of the same client's stops. The table of buckets is bounded: past ``max_clients`` the
least recently seen client is forgotten (it starts again with a full bucket, which is the
state an idle client's bucket would have reached anyway).
"""

import math
import threading
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass

DEFAULT_MAX_CLIENTS = 10_000


@dataclass(frozen=True)
class RateLimit:
    """``rate_per_s`` requests per second on average, ``burst`` at once."""

    rate_per_s: float
    burst: int

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_per_s) and self.rate_per_s > 0):
            raise ValueError(f"rate must be a positive number per s, not {self.rate_per_s!r}")
        if self.burst < 1:
            raise ValueError(f"burst must be at least 1 request, not {self.burst!r}")


@dataclass
class _Bucket:
    tokens: float
    updated: float


class RateLimiter:
    """Token buckets per key on the clock ``monotonic`` (s); thread-safe."""

    def __init__(
        self,
        monotonic: Callable[[], float],
        max_clients: int = DEFAULT_MAX_CLIENTS,
    ) -> None:
        self._monotonic = monotonic
        self._max_clients = max_clients
        self._buckets: OrderedDict[tuple[str, str], _Bucket] = OrderedDict()
        self._lock = threading.Lock()

    def acquire(self, key: tuple[str, str], limit: RateLimit) -> float:
        """Take one token for ``key``: 0.0 if granted, else the seconds until one is there."""
        now = self._monotonic()
        with self._lock:
            bucket = self._bucket(key, limit, now)
            elapsed = max(0.0, now - bucket.updated)
            bucket.tokens = min(float(limit.burst), bucket.tokens + elapsed * limit.rate_per_s)
            bucket.updated = now
            if bucket.tokens >= 1.0:
                bucket.tokens -= 1.0
                return 0.0
            return (1.0 - bucket.tokens) / limit.rate_per_s

    def _bucket(self, key: tuple[str, str], limit: RateLimit, now: float) -> _Bucket:
        bucket = self._buckets.get(key)
        if bucket is None:
            bucket = self._buckets[key] = _Bucket(float(limit.burst), now)
            while len(self._buckets) > self._max_clients:
                self._buckets.popitem(last=False)
        else:
            self._buckets.move_to_end(key)
        return bucket
