"""InMemoryBus: the Bus's semantics in one process, for unit tests of services."""

import threading
from collections.abc import Callable
from typing import Any, TypeVar

import zenoh

from schemas import keys
from services.common.bus.base import Bus, Handling
from services.common.bus.subscription import Subscription
from services.common.errors import BusError

_Entry = TypeVar("_Entry")


class InMemoryNetwork:
    """What connects InMemoryBus instances: give the same network to buses that should talk."""

    def __init__(self) -> None:
        self._lock = threading.RLock()
        self._subscribers: dict[int, tuple[zenoh.KeyExpr, Callable[[str, bytes], None]]] = {}
        self._tokens: dict[int, str] = {}
        self._watchers: dict[int, tuple[zenoh.KeyExpr, Callable[[str, bool], None]]] = {}
        self._queryables: dict[int, tuple[zenoh.KeyExpr, Callable[[], bytes | None]]] = {}
        self._next_id = 0

    def _new_id(self) -> int:
        self._next_id += 1
        return self._next_id

    def _add(self, table: dict[int, _Entry], entry: _Entry) -> int:
        with self._lock:
            handle = self._new_id()
            table[handle] = entry
            return handle

    def _remove(self, table: dict[int, Any], handle: int) -> None:
        with self._lock:
            table.pop(handle, None)

    def _matching(
        self, table: dict[int, tuple[zenoh.KeyExpr, _Entry]], wire_key: str
    ) -> list[_Entry]:
        """The entries of ``table`` whose key expression intersects ``wire_key``."""
        key_expr = _key_expr(wire_key)
        with self._lock:
            return [entry for expr, entry in table.values() if expr.intersects(key_expr)]

    def put(self, wire_key: str, payload: bytes) -> None:
        """Deliver ``payload`` to every subscriber whose key expression intersects ``wire_key``,
        synchronously."""
        for deliver in self._matching(self._subscribers, wire_key):
            deliver(wire_key, payload)

    def listened(self, wire_key: str) -> bool:
        """Whether a subscriber's key expression intersects ``wire_key``."""
        key_expr = _key_expr(wire_key)
        with self._lock:
            return any(expr.intersects(key_expr) for expr, _ in self._subscribers.values())

    def add_subscriber(self, wire_key_expr: str, deliver: Callable[[str, bytes], None]) -> int:
        """Register ``deliver`` for ``wire_key_expr``; returns the handle to remove it."""
        return self._add(self._subscribers, (_key_expr(wire_key_expr), deliver))

    def remove_subscriber(self, handle: int) -> None:
        """Forget the subscriber ``handle`` (unknown handles are ignored)."""
        self._remove(self._subscribers, handle)

    def add_token(self, wire_key: str) -> int:
        """Declare a liveliness token on ``wire_key``; watchers hear it appear if it is its
        key's first."""
        with self._lock:
            handle = self._new_id()
            self._tokens[handle] = wire_key
            was_alive = wire_key in self._tokens_except(handle)
            watchers = self._watchers_of(wire_key)
        if not was_alive:
            for deliver in watchers:
                deliver(wire_key, True)
        return handle

    def remove_token(self, handle: int) -> None:
        """Undeclare token ``handle``; watchers hear it vanish once no other token holds its key."""
        with self._lock:
            wire_key = self._tokens.pop(handle, None)
            if wire_key is None or wire_key in self._tokens.values():
                return
            watchers = self._watchers_of(wire_key)
        for deliver in watchers:
            deliver(wire_key, False)

    def add_watcher(self, wire_key_expr: str, deliver: Callable[[str, bool], None]) -> int:
        """Watch tokens on ``wire_key_expr``: those present are reported at once (zenoh's history),
        then every change."""
        key_expr = _key_expr(wire_key_expr)
        with self._lock:
            handle = self._new_id()
            self._watchers[handle] = (key_expr, deliver)
            present = sorted(
                {key for key in self._tokens.values() if key_expr.intersects(_key_expr(key))}
            )
        for wire_key in present:  # history, as zenoh's history=True
            deliver(wire_key, True)
        return handle

    def remove_watcher(self, handle: int) -> None:
        """Stop the watcher ``handle``."""
        self._remove(self._watchers, handle)

    def add_queryable(self, wire_key: str, answer: Callable[[], bytes | None]) -> int:
        """Answer queries on ``wire_key`` with ``answer()`` (None: no answer); returns the
        handle."""
        return self._add(self._queryables, (_key_expr(wire_key), answer))

    def remove_queryable(self, handle: int) -> None:
        """Stop answering with queryable ``handle``."""
        self._remove(self._queryables, handle)

    def query(self, wire_key: str) -> list[bytes]:
        """What every queryable intersecting ``wire_key`` answers (None answers left out)."""
        answers = self._matching(self._queryables, wire_key)
        return [payload for answer in answers if (payload := answer()) is not None]

    def _tokens_except(self, handle: int) -> set[str]:
        return {key for other, key in self._tokens.items() if other != handle}

    def _watchers_of(self, wire_key: str) -> list[Callable[[str, bool], None]]:
        return self._matching(self._watchers, wire_key)


def _key_expr(text: str) -> zenoh.KeyExpr:
    try:
        return zenoh.KeyExpr(text)
    except zenoh.ZError as error:
        raise BusError(f"invalid key expression {text!r}: {error}") from error


class InMemoryBus(Bus):
    """The Bus's semantics in one process, for unit tests of services.

    Delivery is synchronous, in the publisher's thread, after the payload went through the
    same JSON encode/decode as on the wire. Buses sharing an ``InMemoryNetwork`` see each
    other's messages and tokens; a closed bus's tokens disappear, like a dead session's.
    """

    def __init__(self, network: InMemoryNetwork | None = None, *, prefix: str = "") -> None:
        super().__init__(prefix=prefix)
        self.network = network if network is not None else InMemoryNetwork()
        self._lock = threading.Lock()
        self._entities: set[Subscription] = set()
        self._closed = False

    def _check_open(self) -> None:
        if self._closed:
            raise BusError("bus is closed")

    def publish_raw(self, key: str, payload: bytes) -> None:
        """Deliver ``payload`` on canonical ``key`` (under the bus's prefix) to every matching
        subscriber at once, with no validation."""
        self._check_open()
        self.network.put(keys.with_prefix(key, self.prefix), bytes(payload))

    def listened(self, key: str) -> bool:
        """Whether a bus of the network subscribes to canonical ``key``."""
        self._check_open()
        return self.network.listened(keys.with_prefix(key, self.prefix))

    def _subscribe_raw(
        self, wire_key_expr: str, deliver: Callable[[str, bytes], None], handling: Handling
    ) -> Subscription:
        # Delivery is synchronous: nothing ever queues, so the handling changes nothing.
        self._check_open()
        handle = self.network.add_subscriber(wire_key_expr, deliver)
        return self._track(lambda: self.network.remove_subscriber(handle))

    def _declare_token(self, wire_key: str) -> Subscription:
        self._check_open()
        handle = self.network.add_token(wire_key)
        return self._track(lambda: self.network.remove_token(handle))

    def _declare_queryable(self, wire_key: str, answer: Callable[[], bytes | None]) -> Subscription:
        self._check_open()
        handle = self.network.add_queryable(wire_key, answer)
        return self._track(lambda: self.network.remove_queryable(handle))

    def _query_raw(self, wire_key: str, timeout_s: float) -> list[bytes]:
        self._check_open()
        return self.network.query(wire_key)

    def _watch_tokens(
        self, wire_key_expr: str, deliver: Callable[[str, bool], None]
    ) -> Subscription:
        self._check_open()
        handle = self.network.add_watcher(wire_key_expr, deliver)
        return self._track(lambda: self.network.remove_watcher(handle))

    def _close_transport(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
            entities = list(self._entities)
        for entity in entities:
            entity.close()
