"""The recorder's inbox says when its writer falls behind, and counts how far."""

import logging
import threading

from schemas import MILESTONE_KEY, TARGET_KEY
from schemas.registry import encode
from services.recorder.service import BACKLOG_WARNING, Inbox
from tests.test_mcap import milestone


class SlowWriter:
    """Stands for a recorder whose writer is starved of CPU: it records only once released."""

    def __init__(self) -> None:
        self.released = threading.Event()
        self.recorded = 0

    def record(
        self, key: str, message: object, receive_time_ns: int, payload: bytes | None = None
    ) -> None:
        self.released.wait()
        self.recorded += 1
        self.last = (key, message)


def test_a_writer_behind_by_a_second_of_traffic_is_reported_then_the_backlog_drains(caplog):
    writer = SlowWriter()
    inbox = Inbox(writer)  # type: ignore[arg-type]
    message = encode(milestone(1))
    with caplog.at_level(logging.WARNING, logger="railstep.recorder"):
        for _ in range(BACKLOG_WARNING // 2):
            inbox(MILESTONE_KEY, message)
        inbox.watch_backlog()
        assert caplog.records == []
        for _ in range(BACKLOG_WARNING):
            inbox(MILESTONE_KEY, message)
        inbox.watch_backlog()
        inbox.watch_backlog()  # the same backlog is reported once, not every tick
        [warning] = caplog.records
        assert "messages behind" in warning.getMessage()
    writer.released.set()
    inbox.close()
    assert writer.recorded == 3 * BACKLOG_WARNING // 2
    assert inbox.peak_backlog >= 3 * BACKLOG_WARNING // 2 - 1  # one may be in the writer's hands


def test_a_payload_no_model_accepts_is_logged_and_dropped_and_the_next_one_recorded(caplog):
    writer = SlowWriter()
    writer.released.set()
    inbox = Inbox(writer)  # type: ignore[arg-type]
    with caplog.at_level(logging.WARNING, logger="railstep.recorder"):
        inbox(TARGET_KEY, encode(milestone(1)))  # a milestone on the target key
        inbox(MILESTONE_KEY, b"{not json")
        inbox(MILESTONE_KEY, encode(milestone(2)))
        inbox.close()
    assert writer.recorded == 1
    assert writer.last == (MILESTONE_KEY, milestone(2))
    dropped = [r.getMessage() for r in caplog.records]
    assert len(dropped) == 2 and all(text.startswith("dropped message on ") for text in dropped)
