"""The operator's heartbeat sender: beats while the main loop is healthy, stops when asked."""

import threading
import time

from operator_cli.heartbeat import HeartbeatSender
from schemas import HEARTBEAT_KEY, HEARTBEAT_PERIOD_S, Heartbeat
from schemas.messages import Message
from services.common.bus import InMemoryBus

PATIENCE_S = 15.0


class Beats:
    def __init__(self) -> None:
        self.items: list[Heartbeat] = []
        self._changed = threading.Condition()

    def __call__(self, _key: str, message: Message) -> None:
        assert isinstance(message, Heartbeat)
        with self._changed:
            self.items.append(message)
            self._changed.notify_all()

    def wait_count(self, count: int) -> list[Heartbeat]:
        with self._changed:
            assert self._changed.wait_for(lambda: len(self.items) >= count, PATIENCE_S)
            return list(self.items)

    def count(self) -> int:
        with self._changed:
            return len(self.items)


def test_beats_only_while_healthy_with_consecutive_seq():
    healthy = threading.Event()
    healthy.set()
    with InMemoryBus() as bus:
        beats = Beats()
        bus.subscribe(HEARTBEAT_KEY, beats)
        sender = HeartbeatSender(bus, "operator", healthy.is_set)
        sender.start()
        try:
            first = beats.wait_count(3)
            assert [b.seq for b in first[:3]] == [0, 1, 2]
            assert all(b.source == "operator" for b in first)
            healthy.clear()  # the main loop hangs
            time.sleep(2 * HEARTBEAT_PERIOD_S)  # a beat already being sent may still land
            silent_from = beats.count()
            time.sleep(6 * HEARTBEAT_PERIOD_S)
            assert beats.count() == silent_from
            healthy.set()
            resumed = beats.wait_count(silent_from + 2)
        finally:
            sender.stop()
        seqs = [b.seq for b in resumed]
        assert seqs == list(range(len(seqs)))  # skipped beats use no sequence number
        stopped_at = beats.count()
        time.sleep(3 * HEARTBEAT_PERIOD_S)
        assert beats.count() == stopped_at


def test_a_closed_bus_does_not_kill_the_sender():
    bus = InMemoryBus()
    sender = HeartbeatSender(bus, "operator", lambda: True)
    bus.close()
    sender.start()
    time.sleep(3 * HEARTBEAT_PERIOD_S)
    assert sender._thread.is_alive()
    sender.stop()
    assert not sender._thread.is_alive()
    assert sender.seq == 0
