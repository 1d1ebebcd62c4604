"""Log lines forwarded to the bus as LogRecords."""

import logging

from schemas import LogRecord, log_key
from services.common.bus import InMemoryBus, InMemoryNetwork
from services.common.bus_log import BusLogHandler, level_name


def test_log_lines_become_log_records():
    network = InMemoryNetwork()
    service_bus, listener = InMemoryBus(network), InMemoryBus(network)
    received: list[tuple[str, LogRecord]] = []
    listener.subscribe("railstep/log/*", lambda key, message: received.append((key, message)))
    logger = logging.getLogger("test.bus_log.navigator")
    logger.propagate = False
    handler = BusLogHandler(service_bus, "navigator", clock=lambda: 12.5)
    logger.addHandler(handler)
    try:
        logger.setLevel(logging.DEBUG)
        logger.debug("not forwarded: below the handler's INFO")
        logger.warning("no path to %s", "target")
        service_bus.close()
        logger.error("bus closed: dropped quietly")
    finally:
        logger.removeHandler(handler)
    assert received == [
        (
            log_key("navigator"),
            LogRecord(t=12.5, level="warning", service="navigator", message="no path to target"),
        )
    ]


def test_level_names():
    assert level_name(logging.DEBUG) == "debug"
    assert level_name(logging.INFO + 5) == "info"
    assert level_name(logging.CRITICAL + 10) == "critical"
    assert level_name(0) == "debug"


def test_logging_from_inside_publish_is_not_forwarded_again():
    bus = InMemoryBus()
    logger = logging.getLogger("railstep.bus")
    handler = BusLogHandler(bus, "api", level=logging.WARNING)
    logger.addHandler(handler)
    seen: list[LogRecord] = []
    try:
        # A subscriber that logs on each record would loop forever without the guard.
        bus.subscribe("railstep/log/*", lambda key, message: (seen.append(message), 1 / 0))
        logger.warning("first")
    finally:
        logger.removeHandler(handler)
    assert [message.message for message in seen] == ["first"]
