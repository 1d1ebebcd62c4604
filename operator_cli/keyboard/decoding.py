"""Terminal bytes -> key tokens: one character per key, arrows as UP/DOWN/LEFT/RIGHT.

Pure (no I/O): the shell feeds what it read and, after a lone ESC, calls ``flush``.
"""

from __future__ import annotations

_ARROWS = {"A": "UP", "B": "DOWN", "C": "RIGHT", "D": "LEFT"}
_ESC = 0x1B


class KeyDecoder:
    """Bytes from a terminal -> key tokens: one character, or UP/DOWN/LEFT/RIGHT for arrows.

    Arrows come as ``ESC [ A`` (normal cursor mode) or ``ESC O A`` (application mode), maybe
    with modifiers (``ESC [ 1 ; 2 A``); other escape sequences (function keys...) are dropped.
    A read may end inside a sequence: the tail is kept for the next ``feed``, and the shell
    calls ``flush`` when nothing followed a lone ESC for a while (the Esc key itself).
    """

    def __init__(self) -> None:
        self._buffer = b""

    @property
    def pending(self) -> bool:
        """True while an incomplete escape sequence waits for its next bytes."""
        return bool(self._buffer)

    def flush(self) -> list[str]:
        """Give up on an incomplete escape sequence (the Esc key alone): it is dropped."""
        self._buffer = b""
        return []

    def feed(self, data: bytes) -> list[str]:
        """The key tokens completed by ``data``."""
        buffer = self._buffer + data
        tokens: list[str] = []
        i = 0
        while i < len(buffer):
            if buffer[i] != _ESC:
                # One byte per key: the keys we bind are ASCII; other bytes become unbound tokens.
                tokens.append(chr(buffer[i]))
                i += 1
                continue
            end, token = _escape_sequence(buffer, i)
            if end is None:
                break  # incomplete: wait for more bytes
            if token is not None:
                tokens.append(token)
            i = end
        self._buffer = buffer[i:]
        return tokens


def _escape_sequence(buffer: bytes, start: int) -> tuple[int | None, str | None]:
    """(end, token) of the escape sequence at ``start``; end None when it is incomplete."""
    if start + 1 >= len(buffer):
        return None, None
    kind = chr(buffer[start + 1])
    if kind == "O":  # SS3: ESC O <final>
        if start + 2 >= len(buffer):
            return None, None
        return start + 3, _ARROWS.get(chr(buffer[start + 2]))
    if kind == "[":  # CSI: ESC [ <parameters and intermediates 0x20-0x3f> <final 0x40-0x7e>
        j = start + 2
        while j < len(buffer) and 0x20 <= buffer[j] <= 0x3F:
            j += 1
        if j >= len(buffer):
            return None, None
        if not 0x40 <= buffer[j] <= 0x7E:
            return j, None  # malformed: drop what came so far, decode the rest as keys
        return j + 1, _ARROWS.get(chr(buffer[j]))
    # ESC then an ordinary key: Esc pressed before it (or Alt+key). Drop the ESC only.
    return start + 1, None
