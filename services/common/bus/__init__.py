"""The bus every railstep service talks through; the only package that opens zenoh sessions.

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

The parts, one concern each: ``base`` (the abstract Bus: validation, latches, liveliness
questions), ``subscription`` (closing what a bus declared), ``latch`` and ``liveliness`` (the
state a latch or a liveliness watch keeps), ``zenoh_bus`` (the transport), ``memory`` (the
same semantics in one process, for tests) and ``limits``.
"""

from services.common.bus.base import (
    Bus,
    Handling,
    LivelinessCallback,
    MessageCallback,
    PayloadCallback,
)
from services.common.bus.limits import MAX_PAYLOAD_BYTES, PAYLOAD_QUEUE_SAMPLES, PUMP_JOIN_S
from services.common.bus.memory import InMemoryBus, InMemoryNetwork
from services.common.bus.subscription import Subscription
from services.common.bus.zenoh_bus import ZenohBus

__all__ = [
    "MAX_PAYLOAD_BYTES",
    "PAYLOAD_QUEUE_SAMPLES",
    "PUMP_JOIN_S",
    "Bus",
    "Handling",
    "InMemoryBus",
    "InMemoryNetwork",
    "LivelinessCallback",
    "MessageCallback",
    "PayloadCallback",
    "Subscription",
    "ZenohBus",
]
