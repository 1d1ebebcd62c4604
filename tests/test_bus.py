"""Behaviour of the bus, on two real zenoh sessions over loopback and on InMemoryBus."""

import logging
import socket
import time
from collections.abc import Callable, Iterator

import pytest

from schemas import (
    HEARTBEAT_KEY,
    ROBOT_STATE_KEY,
    STOP_KEY,
    TARGET_KEY,
    Heartbeat,
    MessageError,
    RobotState,
    StopCommand,
    Target,
)
from schemas.registry import encode
from services.common.bus import MAX_PAYLOAD_BYTES, Bus, InMemoryBus, InMemoryNetwork, ZenohBus
from services.common.errors import BusError
from services.common.zenoh_config import build_zenoh_config
from tests.messages import standing_state
from tests.waiting import PATIENCE_S, Inbox, wait_until  # noqa: F401 - other tests import them from here


def free_tcp_endpoint() -> str:
    """A zenoh endpoint on a loopback port that was free a moment ago."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    return f"tcp/127.0.0.1:{port}"


BusFactory = Callable[..., Bus]


@pytest.fixture(params=["memory", "zenoh"])
def connect(request) -> Iterator[BusFactory]:
    """``connect(prefix="", deliver_all=False)`` opens another bus on one shared network.

    For zenoh the first bus is a peer listening on a loopback port, the others clients of
    it; multicast scouting is off so no other zenoh on the machine can join. ``deliver_all``:
    every key's puts block rather than drop under congestion (zenoh only; as a replay's).
    """
    buses: list[Bus] = []
    network = InMemoryNetwork()
    endpoint = free_tcp_endpoint()

    def open_bus(prefix: str = "", deliver_all: bool = False) -> Bus:
        if request.param == "memory":
            bus: Bus = InMemoryBus(network, prefix=prefix)
        elif not buses:
            config = build_zenoh_config(mode="peer", listen=[endpoint], multicast_scouting=False)
            bus = ZenohBus(config, prefix=prefix, deliver_all=deliver_all)
        else:
            config = build_zenoh_config(mode="client", connect=[endpoint], multicast_scouting=False)
            bus = ZenohBus(config, prefix=prefix, deliver_all=deliver_all)
        buses.append(bus)
        return bus

    yield open_bus
    for bus in reversed(buses):
        bus.close()


def target(t: float) -> Target:
    return Target(t=t, x=1.0, y=2.0, theta=0.5, source="test")


def handshake(publisher: Bus, inbox: Inbox, key: str = HEARTBEAT_KEY) -> None:
    """Publish until the subscriber hears: zenoh propagates subscriptions asynchronously."""
    assert wait_until(
        lambda: (
            publisher.publish(key, Heartbeat(t=0, source="probe", seq=0))
            or (any(message.t == 0 for message in inbox.messages()))
        )
    )


def test_messages_cross_in_order(connect):
    sender, receiver = connect(), connect()
    inbox = Inbox()
    receiver.subscribe("railstep/**", inbox)
    handshake(sender, inbox)
    first = len(inbox.items)
    for step in range(1, 51):
        sender.publish(TARGET_KEY, target(step))
    assert inbox.wait_for(lambda items: sum(k == TARGET_KEY for k, _ in items) == 50)
    received = [m for k, m in inbox.items[first:] if k == TARGET_KEY]
    assert received == [target(step) for step in range(1, 51)]


def test_subscription_filters_by_key_expression(connect):
    sender, receiver = connect(), connect()
    stops, everything = Inbox(), Inbox()
    receiver.subscribe(STOP_KEY, stops)
    receiver.subscribe("railstep/**", everything)
    handshake(sender, everything)
    assert wait_until(
        lambda: sender.publish(STOP_KEY, StopCommand(t=1, source="t")) or bool(stops.items)
    )
    sender.publish(TARGET_KEY, target(2))
    assert everything.wait_for(lambda items: any(k == TARGET_KEY for k, _ in items))
    assert {key for key, _ in stops.items} == {STOP_KEY}


def test_malformed_payload_dropped_with_one_log_line(connect, caplog):
    caplog.set_level(logging.WARNING, logger="railstep.bus")
    sender, receiver = connect(), connect()
    inbox = Inbox()
    receiver.subscribe(TARGET_KEY, inbox)
    assert wait_until(lambda: sender.publish(TARGET_KEY, target(0)) or bool(inbox.items))
    caplog.clear()
    before = len(inbox.items)
    sender.publish_raw(TARGET_KEY, b'{"t": 1, "x": "1", "y": 2, "source": "x"}')
    sender.publish(TARGET_KEY, target(7))
    assert inbox.wait_for(lambda items: target(7) in [m for _, m in items])
    after_probes = [m for _, m in inbox.items[before:] if m.t != 0]  # late probes may trail
    assert after_probes == [target(7)]
    drops = [r for r in caplog.records if r.name == "railstep.bus"]
    assert len(drops) == 1
    assert TARGET_KEY in drops[0].getMessage()
    assert "x: Input should be a valid number" in drops[0].getMessage()


def test_failing_callback_does_not_kill_subscription(connect, caplog):
    caplog.set_level(logging.ERROR, logger="railstep.bus")
    sender, receiver = connect(), connect()
    inbox = Inbox()

    def explode_on_first(key, message):
        inbox(key, message)
        if len(inbox.items) == 1:
            raise RuntimeError("boom")

    receiver.subscribe(TARGET_KEY, explode_on_first)
    assert wait_until(lambda: sender.publish(TARGET_KEY, target(0)) or bool(inbox.items))
    sender.publish(TARGET_KEY, target(9))
    assert inbox.wait_for(lambda items: target(9) in [m for _, m in items])
    assert any("boom" in (r.exc_text or "") or r.exc_info for r in caplog.records)


def test_liveliness_appears_and_disappears(connect):
    watcher, service = connect(), connect()
    changes: list[tuple[str, bool]] = []
    watcher.watch_liveliness(lambda name, alive: changes.append((name, alive)))
    token = service.declare_liveliness("navigator")
    assert watcher.wait_for_services(["navigator"], timeout_s=15)
    assert "navigator" in watcher.alive_services()
    token.close()
    token.close()  # idempotent
    assert watcher.wait_for_services_gone(["navigator"], timeout_s=15)
    assert wait_until(lambda: changes[-1:] == [("navigator", False)])
    assert ("navigator", True) in changes


def test_liveliness_history_and_bus_close(connect):
    watcher = connect()
    service = connect()
    service.declare_liveliness("robot")
    service.declare_liveliness("api")
    assert watcher.wait_for_services(["robot", "api"], timeout_s=15)
    late = connect()  # declared after the tokens: sees them through history
    assert late.wait_for_services(["robot", "api"], timeout_s=15)
    service.close()  # a dead process's tokens vanish with its session
    assert watcher.wait_for_services_gone(["robot", "api"], timeout_s=15)


def test_prefix_separates_replay_from_live(connect):
    live_sender, live_receiver = connect(), connect()
    replay_sender, replay_receiver = connect(prefix="replay"), connect(prefix="replay")
    live, replay = Inbox(), Inbox()
    live_receiver.subscribe("railstep/**", live)
    replay_receiver.subscribe("railstep/**", replay)
    handshake(replay_sender, replay)
    handshake(live_sender, live)
    replay_sender.publish(TARGET_KEY, target(5))
    live_sender.publish(TARGET_KEY, target(6))
    assert replay.wait_for(lambda items: (TARGET_KEY, target(5)) in items)
    assert live.wait_for(lambda items: (TARGET_KEY, target(6)) in items)
    assert target(5) not in live.messages()
    assert target(6) not in replay.messages()
    replay_sender.declare_liveliness("replayer")
    assert replay_receiver.wait_for_services(["replayer"], timeout_s=15)
    assert "replayer" not in live_receiver.alive_services()


def test_publish_checks_model_and_closed_bus(connect):
    bus = connect()
    with pytest.raises(MessageError, match="Target"):
        bus.publish(TARGET_KEY, StopCommand(t=0, source="t"))
    with pytest.raises(MessageError):
        bus.publish("railstep/unknown", target(0))
    with pytest.raises(MessageError):
        bus.declare_liveliness("not/one/chunk")
    bus.close()
    bus.close()
    with pytest.raises(BusError):
        bus.publish(TARGET_KEY, target(0))


def test_subscription_close_stops_delivery(connect):
    sender, receiver = connect(), connect()
    inbox, keeper = Inbox(), Inbox()
    subscription = receiver.subscribe(TARGET_KEY, inbox)
    receiver.subscribe(TARGET_KEY, keeper)
    assert wait_until(lambda: sender.publish(TARGET_KEY, target(0)) or bool(inbox.items))
    subscription.close()
    count = len(inbox.items)
    sender.publish(TARGET_KEY, target(3))
    assert keeper.wait_for(lambda items: target(3) in [m for _, m in items])
    assert len(inbox.items) == count


def test_bus_is_a_context_manager():
    network = InMemoryNetwork()
    watcher = InMemoryBus(network)
    with InMemoryBus(network) as bus:
        bus.declare_liveliness("api")
        assert watcher.alive_services() == {"api"}
    assert watcher.alive_services() == frozenset()


def test_a_latest_only_subscriber_that_falls_behind_skips_to_the_newest(connect):
    """A callback slower than the stream: it sees the newest message, not a queue of old ones
    (memory: `bench/bench_subscriber_backlog.py`); closing it ends its thread cleanly."""
    sender, receiver = connect(), connect()
    seen: list[float] = []
    handshake_inbox = Inbox()
    receiver.subscribe(HEARTBEAT_KEY, handshake_inbox)
    handshake(sender, handshake_inbox)

    def slow(_key: str, message: Target) -> None:
        seen.append(message.t)
        time.sleep(0.002)

    subscription = receiver.subscribe(TARGET_KEY, slow, latest_only=True)
    assert wait_until(lambda: sender.publish(TARGET_KEY, target(0.0)) or bool(seen))
    for step in range(1, 1001):
        sender.publish(TARGET_KEY, target(float(step)))
    assert wait_until(lambda: seen[-1] == 1000.0)
    if isinstance(receiver, ZenohBus):
        assert len(seen) < 1000  # over zenoh, most were skipped
    keeper = Inbox()
    receiver.subscribe(TARGET_KEY, keeper)
    assert wait_until(lambda: sender.publish(TARGET_KEY, target(1500.0)) or bool(keeper.items))
    subscription.close()
    count = len(seen)
    sender.publish(TARGET_KEY, target(2000.0))
    assert keeper.wait_for(lambda items: target(2000.0) in [m for _, m in items])
    assert len(seen) == count


def test_subscribe_payloads_hands_over_every_payload_unvalidated_in_order_and_closes(connect):
    """The recorder's subscription: every payload, in order, even one no model accepts (the
    subscriber validates it itself), none past the size limit; closing ends delivery. The
    sender blocks rather than drops under congestion (a target's puts drop: 91 of 500 went
    once under make test's load), so every payload it sent is the receiver's to hand over."""
    sender, receiver = connect(deliver_all=True), connect()
    handshake_inbox = Inbox()
    receiver.subscribe(HEARTBEAT_KEY, handshake_inbox)
    handshake(sender, handshake_inbox)
    payloads: list[tuple[str, bytes]] = []
    subscription = receiver.subscribe_payloads("railstep/**", lambda k, p: payloads.append((k, p)))
    probe = target(10_000.0)
    assert wait_until(lambda: sender.publish(TARGET_KEY, probe) or bool(payloads))
    sender.publish_raw(TARGET_KEY, b"{not json")
    sender.publish_raw(TARGET_KEY, b"x" * (MAX_PAYLOAD_BYTES + 1))
    for step in range(500):
        sender.publish(TARGET_KEY, target(float(step)))
    assert wait_until(lambda: payloads[-1][1] == encode(target(499.0)))
    after_probes = [(k, p) for k, p in payloads if k == TARGET_KEY and p != encode(probe)]
    assert after_probes[0] == (TARGET_KEY, b"{not json")
    assert all(len(p) <= MAX_PAYLOAD_BYTES for _, p in payloads)
    ts = [Target.model_validate_json(p).t for _, p in after_probes[1:]]
    assert ts == [float(step) for step in range(500)]
    subscription.close()
    count = len(payloads)
    keeper = Inbox()
    receiver.subscribe(TARGET_KEY, keeper)
    assert wait_until(lambda: sender.publish(TARGET_KEY, target(2000.0)) or bool(keeper.items))
    assert len(payloads) == count


def robot_state(t: float) -> RobotState:
    """A standing robot state at robot time t (s)."""
    return standing_state(t=t, height=0.3, half_width=0.05, cop=(0.0, 0.0))


def test_a_latched_key_hands_its_newest_message_to_whoever_asks(connect):
    """Two latches hold the newest robot state they heard; a process that starts later asks
    and gets the newest of their answers; nothing latched, or no latch, is None."""
    publisher, early, late = connect(), connect(), connect()
    assert late.get_latest(ROBOT_STATE_KEY, timeout_s=0.5) is None  # nobody latches it yet
    inbox = Inbox()
    early.subscribe(ROBOT_STATE_KEY, inbox)
    holders = [early.latch(ROBOT_STATE_KEY), late.latch(ROBOT_STATE_KEY)]
    assert late.get_latest(ROBOT_STATE_KEY, timeout_s=0.5) is None  # latched, nothing heard
    assert wait_until(lambda: publisher.publish(ROBOT_STATE_KEY, robot_state(0.0)) or inbox.items)
    for step in range(1, 201):
        publisher.publish(ROBOT_STATE_KEY, robot_state(step * 0.005))
    newest = robot_state(200 * 0.005)
    assert wait_until(lambda: late.get_latest(ROBOT_STATE_KEY, timeout_s=0.5) == newest)
    asker = connect()
    assert asker.get_latest(ROBOT_STATE_KEY, timeout_s=0.5) == newest
    for holder in holders:
        holder.close()
    assert asker.get_latest(ROBOT_STATE_KEY, timeout_s=0.5) is None  # gone with its latches
    holder = late.latch(ROBOT_STATE_KEY)
    publisher.publish_raw(ROBOT_STATE_KEY, b"{not a state")  # held as it came, refused on use
    assert wait_until(lambda: asker.get_latest(ROBOT_STATE_KEY, timeout_s=0.5) is None)
    holder.close()
