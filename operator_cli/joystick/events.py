"""The Linux joystick interface's events (``linux/joystick.h``), decoded from bytes (pure).

Each read of /dev/input/jsN yields whole 8-byte ``struct js_event`` records in the host's
byte order: ``u32 time`` (ms, the driver's clock), ``s16 value`` (an axis in
[-32767, 32767], a button 0/1), ``u8 type`` (JS_EVENT_BUTTON, JS_EVENT_AXIS, or'ed with
JS_EVENT_INIT for the state the driver reports on open), ``u8 number`` (which axis or
button). A FIFO fed with the same records stands in for the device in tests.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

JS_EVENT_BUTTON = 0x01
JS_EVENT_AXIS = 0x02
JS_EVENT_INIT = 0x80
EVENT = struct.Struct("=IhBB")
"""One ``struct js_event``: time (ms), value, type, number."""
AXIS_MAX = 32767
"""The value of an axis pushed all the way (the kernel's scale)."""


@dataclass(frozen=True)
class JsEvent:
    """One joystick event: ``time_ms`` (driver clock), ``value``, ``type`` and ``number``."""

    time_ms: int
    value: int
    type: int
    number: int

    @property
    def is_axis(self) -> bool:
        """True for an axis event (initial state included)."""
        return self.type & ~JS_EVENT_INIT == JS_EVENT_AXIS

    @property
    def is_button(self) -> bool:
        """True for a button event (initial state included)."""
        return self.type & ~JS_EVENT_INIT == JS_EVENT_BUTTON

    @property
    def initial(self) -> bool:
        """True for the state the driver reports on open, rather than a change."""
        return bool(self.type & JS_EVENT_INIT)

    def encode(self) -> bytes:
        """The 8 bytes of this event as the driver writes them."""
        return EVENT.pack(self.time_ms & 0xFFFFFFFF, self.value, self.type, self.number)


class EventDecoder:
    """Bytes -> JsEvents; a record split between two reads is completed by the next one."""

    def __init__(self) -> None:
        self._buffer = b""

    @property
    def pending(self) -> int:
        """How many bytes of an incomplete record wait for the next ``feed``."""
        return len(self._buffer)

    def feed(self, data: bytes) -> list[JsEvent]:
        """The events completed by ``data``."""
        buffer = self._buffer + data
        whole = len(buffer) - len(buffer) % EVENT.size
        self._buffer = buffer[whole:]
        return [JsEvent(*fields) for fields in EVENT.iter_unpack(buffer[:whole])]
