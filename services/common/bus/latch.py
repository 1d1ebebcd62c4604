"""What a latch holds between the samples it takes and the queries it answers."""

import threading

from services.common.bus.limits import MAX_PAYLOAD_BYTES


class NewestPayload:
    """The newest payload a latch received (bytes as they came), guarded for two threads."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._payload: bytes | None = None

    def put(self, _wire_key: str, payload: bytes) -> None:
        """Keep ``payload`` as the newest, replacing the one held; one over MAX_PAYLOAD_BYTES
        is not kept."""
        if len(payload) <= MAX_PAYLOAD_BYTES:  # never hand on what no subscriber would take
            with self._lock:
                self._payload = payload

    def get(self) -> bytes | None:
        """The newest payload held, None before the first (never waits)."""
        with self._lock:
            return self._payload
