"""ZenohBus: the Bus over one zenoh 1.x session, the only place a zenoh session is opened."""

import argparse
import logging
import os
import threading
import weakref
from collections.abc import Callable

import zenoh

from schemas import keys
from services.common.bus.base import Bus, Handling
from services.common.bus.limits import PAYLOAD_QUEUE_SAMPLES, PUMP_JOIN_S
from services.common.bus.subscription import Subscription
from services.common.errors import BusError
from services.common.zenoh_config import open_session, zenoh_config_from_args

logger = logging.getLogger("railstep.bus")

# Puts that block rather than drop under load (commands, the recorder's blocks): the contract's.
_BLOCKING_KEYS = keys.RELIABLE_KEYS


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
        self._listened: dict[str, bool] = {}  # wire key -> its publisher's matching status
        self._entities: set[Subscription] = set()
        self._session: zenoh.Session | None = open_session(
            config if config is not None else zenoh.Config(), cancelled
        )
        _close_at_exit(self)
        # Start watching now: tokens already up are reported by the time they're asked for.
        self._alive.ensure_watching()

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

    def listened(self, key: str) -> bool:
        """Whether zenoh knows a subscriber matching canonical ``key``: its publisher's
        matching status, kept by a matching listener that zenoh calls on every change (a dict
        read per call, 200 a second on the robot's loop). A publisher declared just now may
        learn of a subscriber a moment after it appeared; asking zenoh each call cost ~37 us
        in a walking stack, and holding an answer for a while hid a restarted robot's first
        states (its watchdog hold) from every client that was already listening."""
        wire_key = keys.with_prefix(key, self.prefix)
        answer = self._listened.get(wire_key)
        if answer is not None:
            return answer
        return self._watch_matching(wire_key)

    def _watch_matching(self, wire_key: str) -> bool:
        """Declare ``wire_key``'s publisher's matching listener; the status now."""
        publisher = self._publisher(wire_key)

        def on_status(status: zenoh.MatchingStatus) -> None:
            with self._lock:
                self._listened[wire_key] = bool(status.matching)

        try:
            listener = publisher.declare_matching_listener(on_status)
            now = bool(publisher.matching_status.matching)
        except zenoh.ZError as error:
            raise BusError(f"cannot tell who listens on {wire_key}: {error}") from error
        self._track(listener.undeclare)
        with self._lock:  # a change the listener reported since is newer than `now`
            return self._listened.setdefault(wire_key, now)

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
