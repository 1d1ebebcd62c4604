"""The terminal half of the shell: raw keys in, one full-screen status text out (ANSI).

Plain termios + ANSI escapes rather than curses: nothing here needs terminfo beyond what
every xterm-like terminal understands, and the exact bytes are easy to check in a test.
"""

from __future__ import annotations

import contextlib
import os
from typing import Self

from operator_cli.raw_terminal import RawMode, is_terminal

__all__ = ["RawTerminal", "frame", "is_terminal"]

# ANSI / xterm sequences.
ALT_SCREEN_ON = "\x1b[?1049h"  # the shell's scrollback is untouched by the status screen
ALT_SCREEN_OFF = "\x1b[?1049l"
CURSOR_HIDE = "\x1b[?25l"
CURSOR_SHOW = "\x1b[?25h"
HOME = "\x1b[H"
CLEAR_LINE_END = "\x1b[K"
CLEAR_SCREEN_END = "\x1b[J"


def frame(lines: list[str], columns: int, rows: int) -> str:
    """The bytes that repaint the screen with ``lines``, cropped to columns x rows.

    Each line overwrites the previous frame's in place and clears its tail, so the screen
    does not flicker the way a full clear would.
    """
    width = max(1, columns - 1)  # never write the last column: some terminals wrap there
    shown = [line[:width] for line in lines[: max(1, rows)]]
    return HOME + "".join(line + CLEAR_LINE_END + "\r\n" for line in shown) + CLEAR_SCREEN_END


class RawTerminal(RawMode):
    """Keyboard mode and the alternate screen while in use; restores the terminal on exit.

    Restoring runs however the block is left (exception included), so a crash never leaves
    the person's shell without echo; a terminal hung up meanwhile is left as it is.
    """

    def __init__(self, in_fd: int, out_fd: int) -> None:
        super().__init__(in_fd)
        self.in_fd = in_fd
        self.out_fd = out_fd
        self._last_frame = ""

    def __enter__(self) -> Self:
        super().__enter__()
        try:
            self.write(ALT_SCREEN_ON + CURSOR_HIDE)
        except BaseException:
            super().restore()
            raise
        return self

    def restore(self) -> None:
        """Leave the alternate screen, show the cursor, put the saved attributes back."""
        if not self.active:
            return
        try:
            with contextlib.suppress(OSError):  # hung up: no screen left to put back
                self.write(CURSOR_SHOW + ALT_SCREEN_OFF)
        finally:
            super().restore()

    def size(self) -> tuple[int, int]:
        """(columns, rows) of the terminal; 80 x 24 if it cannot tell."""
        try:
            size = os.get_terminal_size(self.out_fd)
        except OSError:
            return 80, 24
        return (size.columns or 80), (size.lines or 24)

    def show(self, lines: list[str], *, force: bool = False) -> None:
        """Repaint with ``lines`` unless the screen already shows exactly them.

        Raises OSError (EIO) when the terminal was hung up.
        """
        columns, rows = self.size()
        text = frame(lines, columns, rows)
        if text != self._last_frame or force:
            self.write(text)
            self._last_frame = text

    def read(self, limit: int = 1024) -> bytes:
        """What the keyboard sent; b'' when the terminal is gone (EOF, or EIO on a hang-up)."""
        try:
            return os.read(self.in_fd, limit)
        except OSError:  # EIO: the terminal was hung up
            return b""

    def write(self, text: str) -> None:
        """Write all of ``text`` (UTF-8) to the terminal; OSError when it was hung up."""
        data = text.encode("utf-8", "replace")
        while data:
            written = os.write(self.out_fd, data)
            data = data[written:]
