"""Python logging to the bus: a service's log lines as LogRecords on railstep/log/<service>."""

import logging
import threading
import time
from collections.abc import Callable

from schemas import keys
from schemas.messages import LogLevel, LogRecord
from services.common.bus import Bus
from services.common.errors import BusError

_LEVELS: tuple[tuple[int, LogLevel], ...] = (
    (logging.CRITICAL, "critical"),
    (logging.ERROR, "error"),
    (logging.WARNING, "warning"),
    (logging.INFO, "info"),
)


def level_name(levelno: int) -> LogLevel:
    """The contract's level for a Python logging level (custom levels round down)."""
    return next((name for threshold, name in _LEVELS if levelno >= threshold), "debug")


class BusLogHandler(logging.Handler):
    """Publishes each log record as a LogRecord stamped by ``clock`` (s, the service's clock).

    Records logged while publishing (e.g. by the bus itself) are not published again, and a
    closed bus silently stops the forwarding: logging must never take a service down.
    """

    def __init__(
        self,
        bus: Bus,
        service: str,
        *,
        clock: Callable[[], float] = time.time,
        level: int = logging.INFO,
    ) -> None:
        super().__init__(level)
        self._bus = bus
        self._service = keys.check_service_name(service)
        self._key = keys.log_key(service)
        self._clock = clock
        self._publishing = threading.local()

    def emit(self, record: logging.LogRecord) -> None:
        """Publish ``record`` on the service's log key, unless logged while publishing; a closing
        bus drops it silently."""
        if getattr(self._publishing, "active", False):
            return
        self._publishing.active = True
        try:
            message = LogRecord(
                t=self._clock(),
                level=level_name(record.levelno),
                service=self._service,
                message=self.format(record),
            )
            self._bus.publish(self._key, message)
        except BusError:
            pass  # the bus is closing: nowhere left to send to
        except Exception:
            self.handleError(record)
        finally:
            self._publishing.active = False
