"""Single-key terminal input, shared by the keyboard operator and ``railstep replay``.

``RawMode`` saves the terminal's attributes, switches it to single keys (no echo, no line
editing) and puts the saved attributes back however the block is left. A terminal that was
hung up meanwhile cannot be restored: that is not an error (there is nobody left to see it),
so restoring never raises for it.
"""

from __future__ import annotations

import contextlib
import os
import termios
from typing import Self


def is_terminal(fd: int) -> bool:
    """True when ``fd`` is a terminal (an invalid or closed fd is not)."""
    try:
        return os.isatty(fd)
    except OSError:
        return False


def keyboard_mode(attributes: list, *, signals: bool = False) -> list:
    """Terminal attributes for reading single keys: no echo, no line editing.

    ``signals`` False (the operator): Ctrl-C, Ctrl-Z and Ctrl-S arrive as bytes instead of
    signals, so Ctrl-C quits through the program like ``q`` and nothing can suspend it or
    freeze its output mid-screen. ``signals`` True (replay, cbreak): Ctrl-C is still SIGINT
    and input CR/LF translation is left alone. Output processing stays on either way, so
    ``\\n`` still returns the carriage.
    """
    iflag, oflag, cflag, lflag, ispeed, ospeed, cc = attributes
    lflag &= ~(termios.ECHO | termios.ICANON)
    if not signals:
        iflag &= ~(termios.IXON | termios.ICRNL | termios.INLCR | termios.IGNCR)
        lflag &= ~(termios.ISIG | termios.IEXTEN)
    cc = list(cc)
    cc[termios.VMIN] = 1
    cc[termios.VTIME] = 0
    return [iflag, oflag, cflag, lflag, ispeed, ospeed, cc]


class RawMode:
    """Single-key mode on terminal ``fd`` while in use; the saved attributes back on exit.

    ``active`` tells whether the mode was entered: with ``required`` False a non-terminal
    ``fd`` is left alone (replay on a pipe); with ``required`` True it raises termios.error.
    """

    def __init__(self, fd: int, *, signals: bool = False, required: bool = True) -> None:
        self.fd = fd
        self.signals = signals
        self.required = required
        self.active = False
        self._saved: list | None = None

    def __enter__(self) -> Self:
        if not self.required and not is_terminal(self.fd):
            return self
        try:
            saved = termios.tcgetattr(self.fd)
            termios.tcsetattr(
                self.fd, termios.TCSADRAIN, keyboard_mode(saved, signals=self.signals)
            )
        except (OSError, termios.error):
            if self.required:
                raise
            return self
        self._saved = saved
        self.active = True
        return self

    def __exit__(self, *_exc: object) -> None:
        self.restore()

    def restore(self) -> None:
        """Put the saved attributes back (once); a hung-up terminal is left as it is."""
        saved, self._saved = self._saved, None
        self.active = False
        if saved is None:
            return
        with contextlib.suppress(OSError, termios.error):
            termios.tcsetattr(self.fd, termios.TCSADRAIN, saved)
