"""The raw-terminal helper shared by the operator and replay, on a real pty."""

import contextlib
import os
import termios

import pytest

from operator_cli.raw_terminal import RawMode, is_terminal, keyboard_mode


@pytest.fixture
def pty_pair():
    master, slave = os.openpty()
    yield master, slave
    for fd in (master, slave):
        with contextlib.suppress(OSError):  # a test may have closed one already
            os.close(fd)


def test_single_keys_without_signals_then_restored(pty_pair):
    _master, slave = pty_pair
    sane = termios.tcgetattr(slave)
    with RawMode(slave) as mode:
        assert mode.active
        lflag = termios.tcgetattr(slave)[3]
        assert not lflag & (termios.ECHO | termios.ICANON | termios.ISIG)
    assert not mode.active
    assert termios.tcgetattr(slave) == sane


def test_cbreak_keeps_signals_and_input_translation():
    sane = [termios.ICRNL | termios.IXON, 0, 0, termios.ECHO | termios.ICANON | termios.ISIG,
            0, 0, [b"\x00"] * 32]  # fmt: skip
    iflag, _o, _c, lflag, _i, _s, cc = keyboard_mode(sane, signals=True)
    assert lflag == termios.ISIG and iflag == sane[0]
    assert (cc[termios.VMIN], cc[termios.VTIME]) == (1, 0)
    iflag, *_rest = keyboard_mode(sane, signals=False)
    assert iflag == 0


def test_not_a_terminal_is_left_alone_unless_required(tmp_path):
    with open(tmp_path / "file", "w") as file:
        assert not is_terminal(file.fileno())
        with RawMode(file.fileno(), required=False) as mode:
            assert not mode.active
        with pytest.raises(termios.error), RawMode(file.fileno()):
            pass
    assert not is_terminal(-1)


def test_restoring_a_terminal_that_is_gone_does_not_raise(pty_pair):
    master, slave = pty_pair
    mode = RawMode(slave).__enter__()
    os.close(master)  # the other side hung up: tcsetattr on the slave now fails with EIO
    with pytest.raises(termios.error):
        termios.tcsetattr(slave, termios.TCSADRAIN, termios.tcgetattr(slave))
    mode.restore()  # nothing to restore any more: no termios.error
    assert not mode.active
