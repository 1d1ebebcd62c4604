"""The keyboard operator (``python -m operator_cli.keyboard``) on the slave side of a real
pseudo-terminal, for the tests that type at it: its screen read continuously, keys sent, a
held key repeated."""

import fcntl
import os
import select
import struct
import subprocess
import sys
import termios
import threading

from tests.waiting import PATIENCE_S

ROWS, COLUMNS = 40, 120


class PtyOperator:
    """The operator running on the slave side of a pty, its output read continuously."""

    def __init__(self, endpoint: str, *extra: str, stderr: int | None = None) -> None:
        self.master, self.slave = os.openpty()
        fcntl.ioctl(self.slave, termios.TIOCSWINSZ, struct.pack("HHHH", ROWS, COLUMNS, 0, 0))
        self.sane = termios.tcgetattr(self.slave)
        env = dict(os.environ, TERM="xterm-256color")
        env.pop("ZENOH_CONFIG", None)
        command = [sys.executable, "-m", "operator_cli.keyboard", "--mode", "client"]
        command += ["--connect", endpoint, "--no-multicast-scouting", *extra]
        self.process = subprocess.Popen(
            command,
            stdin=self.slave,
            stdout=self.slave,
            stderr=self.slave if stderr is None else stderr,
            env=env,
            start_new_session=True,  # our signals reach it only when the test sends them
        )
        self._output = bytearray()
        self._changed = threading.Condition()
        self._closing = threading.Event()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        # Read all the time: a full pty buffer would block the operator's screen writes.
        # Polled, so that hang_up can stop reading before it closes the master.
        while not self._closing.is_set():
            try:
                if not select.select([self.master], [], [], 0.05)[0]:
                    continue
                data = os.read(self.master, 65536)
            except OSError:
                return
            if not data:
                return
            with self._changed:
                self._output += data
                self._changed.notify_all()

    @property
    def output(self) -> str:
        """Everything the operator wrote to its terminal so far, as text."""
        with self._changed:
            return self._output.decode("utf-8", "replace")

    def mark(self) -> int:
        """A position in the output: what comes later is what a key caused."""
        with self._changed:
            return len(self._output)

    def wait_for_text(self, text: str, since: int = 0) -> None:
        """Wait until ``text`` is on the screen after position ``since``; AssertionError
        showing the screen's tail if it is not within PATIENCE_S."""
        with self._changed:
            found = self._changed.wait_for(
                lambda: text.encode() in self._output[since:], PATIENCE_S
            )
        assert found, f"{text!r} not on the screen:\n{self.output[since:][-3000:]}"

    def seen(self, text: str, since: int = 0) -> bool:
        """Whether ``text`` was written after position ``since``."""
        with self._changed:
            return text.encode() in self._output[since:]

    def send(self, keys: bytes) -> None:
        """Type ``keys`` at the operator."""
        os.write(self.master, keys)

    def wait(self) -> int:
        """The operator's exit status, once it exits (within PATIENCE_S)."""
        return self.process.wait(timeout=PATIENCE_S)

    def hang_up(self) -> None:
        """Close the master side, as a terminal emulator closing its window does: the
        operator then reads EOF/EIO from its terminal (no SIGHUP: it is not its ctty)."""
        self._closing.set()
        self._reader.join(PATIENCE_S)
        os.close(self.master)
        self.master = -1

    def close(self) -> None:
        """Kill the operator if it still runs and close both sides of the pty."""
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()
        self._closing.set()
        self._reader.join(PATIENCE_S)
        os.close(self.slave)
        if self.master >= 0:
            os.close(self.master)


class KeyRepeater:
    """Sends one key over and over, as a terminal does while the key is held (every 40 ms,
    near the usual 25-33 Hz autorepeat), from its own thread until ``release``."""

    def __init__(self, operator: PtyOperator, key: bytes, period_s: float = 0.04) -> None:
        self._operator, self._key, self._period_s = operator, key, period_s
        self._released = threading.Event()
        self.sent = 0
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._released.is_set():
            self._operator.send(self._key)
            self.sent += 1
            self._released.wait(self._period_s)

    def release(self) -> None:
        """Let go of the key: stop repeating it."""
        self._released.set()
        self._thread.join(PATIENCE_S)
