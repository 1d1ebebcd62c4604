"""The bus every railstep service talks through; the only module that opens zenoh sessions.

Keys handed to and from a bus are canonical (``railstep/...``); a bus opened with
``prefix="replay"`` puts them on the wire as ``replay/railstep/...`` and strips the prefix on
receipt, so a service is unaware of the prefix it runs under.

Callbacks run on zenoh's threads (a thread of the bus's for a ``latest_only`` subscription and
for ``subscribe_payloads``, joined when the subscription or the bus closes; the publisher's
thread for InMemoryBus), never the main thread, and
two callbacks can run at once: messages arriving from two processes were seen delivered
concurrently on two threads. Guard state shared between callbacks with a lock and keep
callbacks short. A malformed or oversized payload is dropped and logged naming the key and the
reason, one line per key per 10 s with a count (``services.common.rejections``), and an
exception raised by a callback is logged, never raised into zenoh.
"""

import argparse
import logging
import os
import threading
import weakref
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable
from types import TracebackType
from typing import Literal, Self

import zenoh

from schemas import keys
from schemas.errors import MessageError
from schemas.messages import Message
from schemas.registry import check_key_for, decode, encode
from services.common.errors import BusError
from services.common.rejections import RejectionLog
from services.common.zenoh_config import MAX_MESSAGE_BYTES, open_session, zenoh_config_from_args

logger = logging.getLogger("railstep.bus")

MessageCallback = Callable[[str, Message], None]
# How a subscription hands samples over: zenoh's own thread per sample, the newest only, or
# everything in batches (the last two by one thread of the bus's).
Handling = Literal["callback", "latest", "batches"]
PayloadCallback = Callable[[str, bytes], None]
LivelinessCallback = Callable[[str, bool], None]

# The largest railstep message is a few kB (a JointState); anything past this is an attack or a
# bug, and parsing it would stall the delivery thread. Every session and the router cap the
# messages they receive at the same size (zenoh_config.MAX_MESSAGE_BYTES).
MAX_PAYLOAD_BYTES = MAX_MESSAGE_BYTES

# Samples a ``subscribe_payloads`` subscriber may hold before zenoh's receive path waits for it
# (congestion control then applies upstream): ~15 s of a whole stack's traffic at 5x.
PAYLOAD_QUEUE_SAMPLES = 1 << 16

# How long closing a latest_only/batches subscription waits for its thread to finish the
# callback in hand (s); callbacks are short, so this is only reached by a callback stuck.
PUMP_JOIN_S = 5.0

# Commands that must not be dropped under load, unlike the periodic streams they steer.
_BLOCKING_KEYS = frozenset({keys.STOP_KEY, keys.TARGET_KEY})


class Subscription(ABC):
    """A declared subscriber, token or watcher; ``close()`` undeclares it (idempotent)."""

    @abstractmethod
    def close(self) -> None: ...

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


class _Undeclarer(Subscription):
    """Closes a zenoh entity once, however often close() is called."""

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


class _Pair(Subscription):
    """Two entities closed as one, first then second."""

    def __init__(self, first: Subscription, second: Subscription) -> None:
        self._first, self._second = first, second

    def close(self) -> None:
        """Close both parts."""
        self._first.close()
        self._second.close()


class _NewestPayload:
    """The newest payload a latch received (bytes as they came), guarded for two threads."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._payload: bytes | None = None

    def put(self, _wire_key: str, payload: bytes) -> None:
        """Keep ``item`` as the newest, replacing any not yet taken."""
        if len(payload) <= MAX_PAYLOAD_BYTES:  # never hand on what no subscriber would take
            with self._lock:
                self._payload = payload

    def get(self) -> bytes | None:
        """The newest item, waiting for one if none is held."""
        with self._lock:
            return self._payload


class Bus(ABC):
    """Publish/subscribe of railstep messages, liveliness of services."""

    def __init__(self, *, prefix: str = "") -> None:
        self.prefix = keys.check_prefix(prefix)
        self.rejections = RejectionLog(logger)
        self._alive: set[str] = set()
        self._alive_changed = threading.Condition()
        self._liveliness_watch: Subscription | None = None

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
        entity: _Undeclarer

        def forget() -> None:
            with self._lock:
                self._entities.discard(entity)

        entity = _Undeclarer(undeclare, forget)
        with self._lock:
            self._entities.add(entity)
        return entity

    def publish(self, key: str, message: Message) -> None:
        """Publish ``message`` on canonical ``key``; MessageError if it is not key's model."""
        check_key_for(key, message)
        self.publish_raw(key, encode(message))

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
        newest = _NewestPayload()
        subscription = self._subscribe_raw(wire_key, newest.put, "latest")
        try:
            queryable = self._declare_queryable(wire_key, newest.get)
        except BaseException:
            subscription.close()
            raise
        return _Pair(queryable, subscription)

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
        self._ensure_liveliness_watch()
        with self._alive_changed:
            return frozenset(self._alive)

    def wait_for_services(self, services: Iterable[str], timeout_s: float) -> bool:
        """Block until every one of ``services`` is alive; False on timeout."""
        wanted = frozenset(services)
        return self._wait_alive(lambda alive: wanted <= alive, timeout_s)

    def wait_for_services_gone(self, services: Iterable[str], timeout_s: float) -> bool:
        """Block until none of ``services`` is alive; False on timeout."""
        unwanted = frozenset(services)
        return self._wait_alive(lambda alive: not (unwanted & alive), timeout_s)

    def close(self) -> None:
        """Undeclare everything and close the transport; safe to call twice."""
        watch, self._liveliness_watch = self._liveliness_watch, None
        if watch is not None:
            watch.close()
        self._close_transport()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()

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

    def _ensure_liveliness_watch(self) -> None:
        with self._alive_changed:
            if self._liveliness_watch is not None:
                return

        def on_change(service: str, alive: bool) -> None:
            with self._alive_changed:
                if alive:
                    self._alive.add(service)
                else:
                    self._alive.discard(service)
                self._alive_changed.notify_all()

        watch = self.watch_liveliness(on_change)
        with self._alive_changed:
            if self._liveliness_watch is None:
                self._liveliness_watch = watch
                return
        watch.close()  # another thread won the race

    def _wait_alive(self, done: Callable[[frozenset[str]], bool], timeout_s: float) -> bool:
        self._ensure_liveliness_watch()
        with self._alive_changed:
            return self._alive_changed.wait_for(lambda: done(frozenset(self._alive)), timeout_s)


class ZenohBus(Bus):
    """A Bus over one zenoh 1.x session.

    Open it in the process that uses it, after any fork, and close it (``with ZenohBus(...)``):
    a session left open keeps zenoh's threads alive and hangs interpreter exit, so an
    exit hook closes it as a last resort.
    """

    def __init__(
        self,
        config: zenoh.Config | None = None,
        *,
        prefix: str = "",
        cancelled: Callable[[], bool] | None = None,
        deliver_all: bool = False,
    ) -> None:
        """Open the session (``config``, else zenoh's defaults); ``cancelled()`` turning true
        while a client still waits for its router raises OpenCancelled. ``deliver_all``: every
        put blocks while the link is congested instead of dropping (a replay as fast as
        possible must deliver all it reads); by default only commands (targets, stops) block
        and the periodic streams drop their stalest samples."""
        super().__init__(prefix=prefix)
        self._deliver_all = deliver_all
        self._pid = os.getpid()
        self._lock = threading.Lock()
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._entities: set[Subscription] = set()
        self._session: zenoh.Session | None = open_session(
            config if config is not None else zenoh.Config(), cancelled
        )
        _close_at_exit(self)
        # Start watching now: tokens already up are reported by the time they're asked for.
        self._ensure_liveliness_watch()

    @classmethod
    def from_args(
        cls,
        args: argparse.Namespace,
        *,
        prefix: str = "",
        cancelled: Callable[[], bool] | None = None,
        deliver_all: bool = False,
    ) -> "ZenohBus":
        """A bus configured by the flags of ``add_zenoh_arguments`` (or ``$ZENOH_CONFIG``)."""
        return cls(
            zenoh_config_from_args(args),
            prefix=prefix,
            cancelled=cancelled,
            deliver_all=deliver_all,
        )

    @property
    def session(self) -> zenoh.Session:
        """The open zenoh session; BusError once closed or in a forked child."""
        session = self._session
        if session is None:
            raise BusError("bus is closed")
        if os.getpid() != self._pid:
            raise BusError("zenoh session opened before fork: open the bus in the child")
        return session

    def _publisher(self, wire_key: str) -> zenoh.Publisher:
        session = self.session  # checked before the lock: a forked child may find it held
        with self._lock:
            publisher = self._publishers.get(wire_key)
            if publisher is None:
                blocking = self._deliver_all or keys.canonical_key(wire_key) in _BLOCKING_KEYS
                publisher = session.declare_publisher(
                    wire_key,
                    encoding=zenoh.Encoding.APPLICATION_JSON,
                    congestion_control=(
                        zenoh.CongestionControl.BLOCK if blocking else zenoh.CongestionControl.DROP
                    ),
                    # Small periodic messages: send each at once rather than batch them.
                    express=True,
                )
                self._publishers[wire_key] = publisher
            return publisher

    def publish_raw(self, key: str, payload: bytes) -> None:
        """Put ``payload`` on canonical ``key`` (under the bus's prefix) with no validation;
        BusError if zenoh refuses."""
        wire_key = keys.with_prefix(key, self.prefix)
        try:
            self._publisher(wire_key).put(payload)
        except zenoh.ZError as error:
            raise BusError(f"cannot publish on {wire_key}: {error}") from error

    def _subscribe_raw(
        self, wire_key_expr: str, deliver: Callable[[str, bytes], None], handling: Handling
    ) -> Subscription:
        def on_sample(sample: zenoh.Sample) -> None:
            if sample.kind == zenoh.SampleKind.PUT:
                deliver(str(sample.key_expr), sample.payload.to_bytes())

        # A channel is drained by one thread of ours: a one-slot ring keeps the newest sample
        # only; a FIFO is emptied a batch at a time.
        handlers = {
            "latest": lambda: zenoh.handlers.RingChannel(1),
            "batches": lambda: zenoh.handlers.FifoChannel(PAYLOAD_QUEUE_SAMPLES),
            "callback": lambda: on_sample,
        }
        try:
            subscriber = self.session.declare_subscriber(wire_key_expr, handlers[handling]())
        except zenoh.ZError as error:
            raise BusError(f"cannot subscribe to {wire_key_expr}: {error}") from error
        if handling == "callback":
            return self._track(subscriber.undeclare)
        # Not a daemon, and joined when undeclared: a daemon thread still inside zenoh's recv
        # when the interpreter finalizes is killed there (pthread_exit unwinding through
        # zenoh's Rust frames), which aborts the process: "FATAL: exception not rethrown".
        pump = threading.Thread(
            target=_pump, args=(subscriber.handler, on_sample), name=f"{handling} {wire_key_expr}"
        )
        pump.start()

        def undeclare_and_join() -> None:
            subscriber.undeclare()  # closes the channel: the pump's recv returns
            if threading.current_thread() is not pump:  # a callback closing its own subscription
                pump.join(PUMP_JOIN_S)
                if pump.is_alive():
                    logger.warning("%s still running %g s after undeclare", pump.name, PUMP_JOIN_S)

        return self._track(undeclare_and_join)

    def _declare_token(self, wire_key: str) -> Subscription:
        try:
            token = self.session.liveliness().declare_token(wire_key)
        except zenoh.ZError as error:
            raise BusError(f"cannot declare liveliness {wire_key}: {error}") from error
        return self._track(token.undeclare)

    def _declare_queryable(self, wire_key: str, answer: Callable[[], bytes | None]) -> Subscription:
        def on_query(query: zenoh.Query) -> None:
            payload = answer()
            try:
                if payload is not None:
                    query.reply(wire_key, payload)
            except zenoh.ZError as error:  # the querier went away, or the session closes
                logger.debug("cannot answer a query on %s: %s", wire_key, error)

        try:
            queryable = self.session.declare_queryable(wire_key, on_query)
        except zenoh.ZError as error:
            raise BusError(f"cannot latch {wire_key}: {error}") from error
        return self._track(queryable.undeclare)

    def _query_raw(self, wire_key: str, timeout_s: float) -> list[bytes]:
        try:
            replies = self.session.get(
                wire_key,
                # Every latch, and every answer: the newest is chosen by t, not by zenoh.
                target=zenoh.QueryTarget.ALL,
                consolidation=zenoh.ConsolidationMode.NONE,
                timeout=timeout_s,
            )
            return [reply.ok.payload.to_bytes() for reply in replies if reply.ok is not None]
        except zenoh.ZError as error:
            raise BusError(f"cannot query {wire_key}: {error}") from error

    def _watch_tokens(
        self, wire_key_expr: str, deliver: Callable[[str, bool], None]
    ) -> Subscription:
        def on_sample(sample: zenoh.Sample) -> None:
            deliver(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

        try:
            subscriber = self.session.liveliness().declare_subscriber(
                wire_key_expr, on_sample, history=True
            )
        except zenoh.ZError as error:
            raise BusError(f"cannot watch liveliness {wire_key_expr}: {error}") from error
        return self._track(subscriber.undeclare)

    def _close_transport(self) -> None:
        with self._lock:
            session, self._session = self._session, None
            entities = list(self._entities)
            self._publishers.clear()
        if session is None:
            return
        if os.getpid() != self._pid:
            return  # a forked child must not touch the parent's zenoh runtime
        for entity in entities:
            entity.close()
        try:
            session.close()
        except zenoh.ZError as error:
            logger.warning("closing zenoh session: %s", error)


def _close_at_exit(bus: "ZenohBus") -> None:
    """Close ``bus`` when the interpreter exits, if it is still open then.

    zenoh-python runs its callbacks on non-daemon Python threads, and the interpreter joins
    those before it runs ``atexit`` hooks: an open session would hang exit forever. The hook
    that runs before that join is ``threading._register_atexit`` (what concurrent.futures
    uses). It holds the bus weakly so a closed, dropped bus is not kept alive.
    """
    bus_ref = weakref.ref(bus)

    def close_if_open() -> None:
        still_open = bus_ref()
        if still_open is not None:
            still_open.close()

    threading._register_atexit(close_if_open)  # type: ignore[attr-defined]


def _pump(receiver: "zenoh.handlers.Handler", on_sample: Callable) -> None:
    """Hand every sample a channel holds to ``on_sample``, until it is undeclared: wait for
    one, then take all that are waiting without letting go of the GIL in between.

    Receives through the handler, not the subscriber: undeclaring a subscriber that another
    thread is blocked receiving on aborts the process (zenoh 1.10)."""
    while True:
        try:
            sample = receiver.recv()
            while sample is not None:
                on_sample(sample)
                sample = receiver.try_recv()
        except zenoh.ZError:  # undeclared: the channel is closed
            return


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

    def put(self, wire_key: str, payload: bytes) -> None:
        """Deliver ``payload`` to every subscriber whose key expression intersects ``wire_key``,
        synchronously."""
        key_expr = _key_expr(wire_key)
        with self._lock:
            targets = [cb for expr, cb in self._subscribers.values() if expr.intersects(key_expr)]
        for deliver in targets:
            deliver(wire_key, payload)

    def add_subscriber(self, wire_key_expr: str, deliver: Callable[[str, bytes], None]) -> int:
        """Register ``deliver`` for ``wire_key_expr``; returns the handle to remove it."""
        with self._lock:
            handle = self._new_id()
            self._subscribers[handle] = (_key_expr(wire_key_expr), deliver)
            return handle

    def remove_subscriber(self, handle: int) -> None:
        """Forget the subscriber ``handle`` (unknown handles are ignored)."""
        with self._lock:
            self._subscribers.pop(handle, None)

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
        with self._lock:
            self._watchers.pop(handle, None)

    def add_queryable(self, wire_key: str, answer: Callable[[], bytes | None]) -> int:
        """Answer queries on ``wire_key`` with ``answer()`` (None: no answer); returns the
        handle."""
        with self._lock:
            handle = self._new_id()
            self._queryables[handle] = (_key_expr(wire_key), answer)
            return handle

    def remove_queryable(self, handle: int) -> None:
        """Stop answering with queryable ``handle``."""
        with self._lock:
            self._queryables.pop(handle, None)

    def query(self, wire_key: str) -> list[bytes]:
        """What every queryable intersecting ``wire_key`` answers (None answers left out)."""
        key_expr = _key_expr(wire_key)
        with self._lock:
            answers = [a for expr, a in self._queryables.values() if expr.intersects(key_expr)]
        return [payload for answer in answers if (payload := answer()) is not None]

    def _tokens_except(self, handle: int) -> set[str]:
        return {key for other, key in self._tokens.items() if other != handle}

    def _watchers_of(self, wire_key: str) -> list[Callable[[str, bool], None]]:
        key_expr = _key_expr(wire_key)
        return [cb for expr, cb in self._watchers.values() if expr.intersects(key_expr)]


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
