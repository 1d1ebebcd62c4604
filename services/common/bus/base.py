"""The abstract Bus: validated publish/subscribe, latches and liveliness over any transport.

A transport (``ZenohBus``, ``InMemoryBus``) implements the few raw methods marked "to
implement"; everything a service calls is here, once, on top of them.
"""

import logging
from abc import abstractmethod
from collections.abc import Callable, Iterable
from typing import Literal

from schemas import keys
from schemas.errors import MessageError
from schemas.messages import Message
from schemas.registry import check_key_for, decode, encode
from services.common.bus.latch import NewestPayload
from services.common.bus.limits import MAX_PAYLOAD_BYTES
from services.common.bus.liveliness import AliveServices
from services.common.bus.subscription import Subscription, SubscriptionPair, Undeclarer
from services.common.closing import Closing
from services.common.rejections import RejectionLog

logger = logging.getLogger("railstep.bus")

MessageCallback = Callable[[str, Message], None]
# How a subscription hands samples over: zenoh's own thread per sample, the newest only, or
# everything in batches (the last two by one thread of the bus's).
Handling = Literal["callback", "latest", "batches"]
PayloadCallback = Callable[[str, bytes], None]
LivelinessCallback = Callable[[str, bool], None]


class Bus(Closing):
    """Publish/subscribe of railstep messages, liveliness of services."""

    def __init__(self, *, prefix: str = "") -> None:
        self.prefix = keys.check_prefix(prefix)
        self.rejections = RejectionLog(logger)
        self._alive = AliveServices(self.watch_liveliness)

    # -- to implement -------------------------------------------------------------------
    @abstractmethod
    def publish_raw(self, key: str, payload: bytes) -> None:
        """Put ``payload`` on canonical ``key`` without validation (for replays and tests)."""

    @abstractmethod
    def _subscribe_raw(
        self, wire_key_expr: str, deliver: Callable[[str, bytes], None], handling: Handling
    ) -> Subscription: ...

    @abstractmethod
    def _declare_token(self, wire_key: str) -> Subscription: ...

    @abstractmethod
    def _declare_queryable(
        self, wire_key: str, answer: Callable[[], bytes | None]
    ) -> Subscription: ...

    @abstractmethod
    def _query_raw(self, wire_key: str, timeout_s: float) -> list[bytes]:
        """The payloads every queryable on ``wire_key`` answered within ``timeout_s``."""

    @abstractmethod
    def _watch_tokens(
        self, wire_key_expr: str, deliver: Callable[[str, bool], None]
    ) -> Subscription: ...

    @abstractmethod
    def _close_transport(self) -> None: ...

    # -- public API ---------------------------------------------------------------------
    def _track(self, undeclare: Callable[[], None]) -> Subscription:
        """An entity to undeclare at close (subclasses hold `_lock` and `_entities`)."""
        entity: Undeclarer

        def forget() -> None:
            with self._lock:
                self._entities.discard(entity)

        entity = Undeclarer(undeclare, forget)
        with self._lock:
            self._entities.add(entity)
        return entity

    def publish(self, key: str, message: Message) -> None:
        """Publish ``message`` on canonical ``key``; MessageError if it is not key's model."""
        check_key_for(key, message)
        self.publish_raw(key, encode(message))

    def listened(self, key: str) -> bool:
        """Whether some subscriber now matches canonical ``key`` (a put would reach someone);
        True where the transport cannot tell. For publishers that hold what nobody hears yet
        (the recorder's blocks, services.common.blocks)."""
        return True

    def subscribe(
        self, key_expr: str, callback: MessageCallback, *, latest_only: bool = False
    ) -> Subscription:
        """Call ``callback(key, message)`` for every valid message on ``key_expr``.

        ``key_expr`` is canonical and may hold wildcards (``railstep/**``); ``key`` is the
        canonical key of each message. ``latest_only``: for a stream of states of which only
        the newest matters (one key): a callback that falls behind skips to the newest message
        instead of queueing the ones it missed (zenoh-python queues without bound, see
        ``bench/bench_subscriber_backlog.py``).
        """
        wire_key_expr = keys.with_prefix(key_expr, self.prefix)

        def deliver(wire_key: str, payload: bytes) -> None:
            self._deliver(wire_key, payload, callback)

        return self._subscribe_raw(wire_key_expr, deliver, "latest" if latest_only else "callback")

    def subscribe_payloads(self, key_expr: str, callback: PayloadCallback) -> Subscription:
        """Call ``callback(key, payload)`` for every message on ``key_expr``, NOT validated:
        for a consumer that must take everything and validates off zenoh's threads (the
        recorder). Oversized payloads are still dropped here. Samples are handed over in
        batches, so a callback starved of the GIL does not fall behind one sample at a time;
        past PAYLOAD_QUEUE_SAMPLES waiting, zenoh's receive path waits for it."""
        wire_key_expr = keys.with_prefix(key_expr, self.prefix)

        def deliver(wire_key: str, payload: bytes) -> None:
            key = self._checked_key(wire_key, payload)
            if key is None:
                return
            try:
                callback(key, payload)
            except Exception:
                logger.exception("subscriber callback failed on %s", wire_key)

        return self._subscribe_raw(wire_key_expr, deliver, "batches")

    def latch(self, key: str) -> Subscription:
        """Hold the newest message published on canonical ``key`` (one key, no wildcard) and
        answer queries on ``key`` with it: ``key`` becomes latched for whoever asks with
        ``get_latest`` (a process that restarts). The payload is held as it came, not
        decoded, and only the newest is taken (a one-slot ring): latching a 200 Hz stream costs
        a copy per sample. Closing the subscription ends both."""
        wire_key = keys.with_prefix(key, self.prefix)
        newest = NewestPayload()
        subscription = self._subscribe_raw(wire_key, newest.put, "latest")
        try:
            queryable = self._declare_queryable(wire_key, newest.get)
        except BaseException:
            subscription.close()
            raise
        return SubscriptionPair(queryable, subscription)

    def get_latest(self, key: str, timeout_s: float) -> Message | None:
        """The newest message the latches of canonical ``key`` hold: of their answers within
        ``timeout_s`` (s), the valid one with the largest ``t``; None when none answered. An
        answer that is not ``key``'s model is dropped with one log line."""
        wire_key = keys.with_prefix(key, self.prefix)
        messages = []
        for payload in self._query_raw(wire_key, timeout_s):
            try:
                messages.append(decode(key, payload))
            except MessageError as error:
                logger.warning("dropped latched answer on %s: %s", wire_key, error)
        return max(messages, key=lambda message: message.t, default=None)

    def declare_liveliness(self, service: str) -> Subscription:
        """Announce ``service`` as up until the returned token (or the bus) is closed."""
        return self._declare_token(keys.alive_key(service, self.prefix))

    def watch_liveliness(self, callback: LivelinessCallback) -> Subscription:
        """Call ``callback(service, alive)`` for services already up and on every change."""

        def deliver(wire_key: str, alive: bool) -> None:
            try:
                service = keys.parse_alive_key(wire_key)
            except MessageError as error:
                logger.warning("ignoring liveliness token %s: %s", wire_key, error)
                return
            try:
                callback(service, alive)
            except Exception:
                logger.exception("liveliness callback failed for %s", wire_key)

        return self._watch_tokens(keys.alive_key_expr(self.prefix), deliver)

    def alive_services(self) -> frozenset[str]:
        """Services whose liveliness token is currently seen."""
        return self._alive.snapshot()

    def wait_for_services(self, services: Iterable[str], timeout_s: float) -> bool:
        """Block until every one of ``services`` is alive; False on timeout."""
        wanted = frozenset(services)
        return self._alive.wait(lambda alive: wanted <= alive, timeout_s)

    def wait_for_services_gone(self, services: Iterable[str], timeout_s: float) -> bool:
        """Block until none of ``services`` is alive; False on timeout."""
        unwanted = frozenset(services)
        return self._alive.wait(lambda alive: not (unwanted & alive), timeout_s)

    def close(self) -> None:
        """Undeclare everything and close the transport; safe to call twice."""
        self._alive.close()
        self._close_transport()

    # -- shared machinery ---------------------------------------------------------------
    def _checked_key(self, wire_key: str, payload: bytes) -> str | None:
        """The canonical key of a payload worth decoding, or None (logged) if it is not."""
        if len(payload) > MAX_PAYLOAD_BYTES:
            reason = f"{len(payload)} bytes, over the {MAX_PAYLOAD_BYTES}-byte limit"
            self.rejections.reject(wire_key, reason)
            return None
        try:
            return keys.canonical_key(wire_key)
        except MessageError as error:
            self.rejections.reject(wire_key, str(error))
            return None

    def _deliver(self, wire_key: str, payload: bytes, callback: MessageCallback) -> None:
        key = self._checked_key(wire_key, payload)
        if key is None:
            return
        try:
            message = decode(key, payload)
        except MessageError as error:
            self.rejections.reject(wire_key, str(error))
            return
        try:
            callback(key, message)
        except Exception:
            logger.exception("subscriber callback failed on %s", wire_key)
