"""The control link's two ends: the robot listens (`LinkServer`), the pattern generator connects
(`LinkClient`), over a unix-domain SOCK_SEQPACKET socket; the frames are `schemas.control_link`.

Where: ``--control-link PATH``, by default ``<state dir>/control-link/<bus>.sock`` where
``<bus>`` is a digest of the ``--connect`` endpoints, so a robot and a pattern generator of
one bus meet there and two stacks on one host never do. ``off`` disables it; then, and
whenever no link is up, the two talk over zenoh as before (``railstep/robot/state``,
``railstep/joint/command``).

Who: the directory is made mode 0700 and the socket 0600 (refused if the directory is
someone else's or open to others); the robot takes a peer of its own uid only (SO_PEERCRED),
and unless ``--insecure`` only one that proves it holds the pattern generator's bus password
(HMAC-SHA256 of the robot's nonce; the robot proves it in turn). One driver at a time: a
second peer is refused while the first is connected. Each refusal is one log line.

The robot's loop runs the link on its own thread, no hop: `LinkServer.send_state` after the
tick, `LinkServer.wait_for_answer` (poll on the socket) for the answer the next tick needs,
`LinkServer.take` before the next tick. Only the handshake runs on a helper thread, off the
hot path.

The pipeline (`AnswerPipeline`, the contract of ``schemas.control_link``): the pattern
generator answers every state, in order, with a command or an idle frame stamped with that
state's t. With a command lag of L ticks the tick after state k has been sent executes exactly
the answer to state k - L (lockstep at L = 0), waiting for it up to the robot's command wait;
never an older or a newer one. An answer that has not come by then is missed (the robot goes
on as when commands stop: the last one, then the watchdog) and, should it come later, dropped.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import hmac
import logging
import os
import secrets
import select
import socket
import stat
import struct
import threading
import time
from collections import deque
from pathlib import Path

from schemas import JointCommand, RobotState
from schemas import control_link as wire
from services.common.errors import ControlLinkError
from services.common.rejections import RejectionLog
from services.common.zenoh_config import (
    CREDENTIALS_FILE,
    DEFAULT_ROUTER_ENDPOINT,
    credentials_dir,
    read_credentials,
    state_dir,
)

logger = logging.getLogger("railstep.control_link")

OFF = "off"
AUTO = "auto"
HANDSHAKE_TIMEOUT_S = 1.0  # a peer that has not said hello by then is dropped
RECONNECT_S = 0.2  # wall s between a pattern generator's attempts to (re)connect (~20 us each)
_SUN_PATH_MAX = 107  # bytes of a unix socket path (sockaddr_un.sun_path, NUL excluded)
_PEERCRED = struct.Struct("3i")  # struct ucred: pid, uid, gid
_DEAD = select.POLLHUP | select.POLLERR | getattr(select, "POLLRDHUP", 0)
_WIRE_KEY = "control link"  # the rejection log's key for bad frames


def add_control_link_argument(parser: argparse.ArgumentParser, role: str) -> None:
    """``--control-link PATH|off``: ``role`` says what this command does with it ("the robot
    listens there", "the pattern generator connects there", ...)."""
    parser.add_argument(
        "--control-link",
        default=AUTO,
        metavar="PATH|off",
        help=f"unix socket on which the robot and the pattern generator exchange state and "
        f"command without the router ({role}); default {AUTO}: "
        f"<state dir>/{wire.SOCKET_SUBDIR}/<digest of --connect>.sock; off: zenoh only",
    )


def link_path(args: argparse.Namespace) -> Path | None:
    """The socket path the flags ask for, or None for ``--control-link off``."""
    value = getattr(args, "control_link", AUTO) or AUTO
    if value == OFF:
        return None
    if value != AUTO:
        return Path(value).expanduser()
    endpoints = sorted(getattr(args, "connect", None) or [DEFAULT_ROUTER_ENDPOINT])
    digest = hashlib.sha256("\n".join(endpoints).encode()).hexdigest()[:16]
    return state_dir(getattr(args, "state_dir", None)) / wire.SOCKET_SUBDIR / f"{digest}.sock"


def driver_credential(args: argparse.Namespace) -> bytes | None:
    """The pattern generator's bus password from the state directory (None with
    ``--insecure``, or when ``railstep up`` wrote none there)."""
    if getattr(args, "insecure", False):
        return None
    dictionary = credentials_dir(state_dir(getattr(args, "state_dir", None))) / CREDENTIALS_FILE
    password = read_credentials(dictionary).get(wire.DRIVER_USER)
    return None if password is None else password.encode()


def _mac(credential: bytes | None, context: bytes, nonce: bytes) -> bytes:
    if credential is None:
        return bytes(wire.MAC_BYTES)
    return hmac.new(credential, context + nonce, hashlib.sha256).digest()


def _private_dir(path: Path) -> None:
    """Make ``path``'s directory mode 0700; ControlLinkError if it is not ours alone."""
    directory = path.parent
    try:
        directory.mkdir(mode=0o700, parents=True, exist_ok=True)
        info = directory.stat()
    except OSError as error:
        raise ControlLinkError(f"cannot make {directory}: {error}") from error
    if info.st_uid != os.geteuid():
        raise ControlLinkError(f"{directory} belongs to uid {info.st_uid}, not to this user")
    if info.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ControlLinkError(
            f"{directory} is open to others (mode {stat.filemode(info.st_mode)}): chmod 700 it"
        )


def _check_length(path: Path) -> None:
    if len(os.fsencode(path)) > _SUN_PATH_MAX:
        raise ControlLinkError(f"{path} is longer than a unix socket path may be")


def peer_credentials(sock: socket.socket) -> tuple[int, int, int]:
    """(pid, uid, gid) of a connected unix socket's peer, from the kernel (SO_PEERCRED)."""
    raw = sock.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, _PEERCRED.size)
    return _PEERCRED.unpack(raw)


class AnswerPipeline:
    """Which answer each robot tick executes on the control link, and the account of it; pure
    (no socket, no clock).

    ``lag`` (ticks, >= 0): the tick after state k was sent takes the answer to state k - lag.
    The robot calls `sent` for each state it sends, `take` once before each tick, and feeds
    every answer that arrives (a command, or None for an idle frame) to `arrived`. States are
    named by their robot time t (s), which each answer echoes exactly.

    Counted: ``expected`` ticks that had an answer due; ``on_time`` of them took it;
    ``missed`` did not (it had not come); ``late`` answers that came after their tick had gone
    without them (dropped); ``superseded`` answers that came in time but were passed over by a
    tick taking a later one (0 while the pattern generator answers every state in order);
    ``late_waits`` ticks whose answer was not there yet when the robot was ready to wait.
    """

    MAX_QUEUED = 64  # answers held at most (a peer answering states never sent cannot grow it)

    def __init__(self, lag: int) -> None:
        if lag < 0:
            raise ValueError(f"command lag must be >= 0 ticks, got {lag}")
        self.lag = lag
        self.expected = self.on_time = self.missed = self.late = 0
        self.superseded = self.late_waits = 0
        self.reset()

    def reset(self) -> None:
        """Forget the states sent and the answers held (a new peer: nothing is due from it
        until it has answered a state of its own); the counts are kept."""
        self._sent: deque[float] = deque(maxlen=self.lag + 1)
        self._answers: deque[tuple[float, JointCommand | None]] = deque(maxlen=self.MAX_QUEUED)
        self._closed_through = -float("inf")  # robot time of the last state whose tick went
        self.answered_t = -float("inf")  # robot time of the newest state answered

    @property
    def due_t(self) -> float | None:
        """Robot time (s) of the state the next tick executes the answer to, None while fewer
        than lag + 1 states were sent."""
        return self._sent[0] if len(self._sent) > self.lag else None

    def sent(self, t: float) -> None:
        """A state stamped ``t`` (robot s) went to the pattern generator."""
        self._sent.append(t)

    def arrived(self, t: float, command: JointCommand | None) -> None:
        """The answer to the state stamped ``t``: a command, or None (an idle frame)."""
        self.answered_t = max(self.answered_t, t)
        if t <= self._closed_through:
            self.late += 1
            return
        self._answers.append((t, command))

    def answered(self) -> bool:
        """The answer the next tick takes has come (or nothing is due, or a later one came:
        answers come in order, so the due one never will)."""
        due = self.due_t
        return due is None or self.answered_t >= due

    def waiting(self) -> None:
        """The robot is ready for the next tick and its answer has not come: count the wait."""
        self.late_waits += 1

    def take(self) -> JointCommand | None:
        """The command the tick about to run executes: the answer to the due state, None when
        nothing is due, the answer is idle, or it has not come (missed)."""
        due = self.due_t
        if due is None:
            return None
        self.expected += 1
        self._closed_through = due
        answers = self._answers
        while answers and answers[0][0] < due:
            answers.popleft()
            self.superseded += 1
        if answers and answers[0][0] == due:
            self.on_time += 1
            return answers.popleft()[1]
        self.missed += 1
        return None

    @property
    def on_time_share(self) -> float:
        """on_time / expected (1.0 before any answer was due)."""
        return self.on_time / self.expected if self.expected else 1.0

    def summary(self) -> str:
        """The account, for the robot's exit line."""
        return (
            f"lag {self.lag}: answer to the state {self.lag} tick(s) back on {self.on_time}/"
            f"{self.expected} ticks ({100 * self.on_time_share:.2f}%), {self.late_waits} late "
            f"waits, {self.missed} missed, {self.late} late answers dropped, "
            f"{self.superseded} superseded"
        )


class LinkServer:
    """The robot's end: listens at ``path``, takes one authenticated pattern generator.

    ``credential``: the pattern generator's bus password (None: no credential asked, an
    ``--insecure`` stack; the filesystem permissions and the uid check still hold).
    ``lag``: the command lag in ticks (`AnswerPipeline`).
    Not thread-safe beyond the handshake thread: the loop's thread calls everything else.
    """

    def __init__(self, path: Path, credential: bytes | None, lag: int = 0) -> None:
        self.path = path
        self.credential = credential
        self.rejections = RejectionLog(logger)
        self.refused = 0  # peers turned away (uid, credential, busy)
        self.commands = 0  # commands received over the link
        self.dropped_states = 0  # states not sent: the peer's buffer was full
        self.pipeline = AnswerPipeline(lag)  # which answer each tick takes, and the account
        self._listener: socket.socket | None = None
        self._lock = threading.Lock()
        self._peer: socket.socket | None = None
        self._peer_pid = 0
        self._pending: tuple[socket.socket, int] | None = None
        self._poll = select.poll()
        self._answered_at = -float("inf")  # wall s (monotonic) of the last answer
        self._closing = threading.Event()
        self._thread: threading.Thread | None = None
        self._inode: int | None = None

    # --- lifecycle ----------------------------------------------------------------------

    def start(self) -> None:
        """Bind and listen (a stale socket of a dead robot is replaced); ControlLinkError if
        the path cannot be used or a live robot listens there already."""
        _check_length(self.path)
        _private_dir(self.path)
        if self.path.exists() or self.path.is_symlink():
            if not stat.S_ISSOCK(self.path.lstat().st_mode):
                raise ControlLinkError(f"{self.path} exists and is not a socket")
            if _listening(self.path):
                raise ControlLinkError(f"another robot listens on {self.path}")
            self.path.unlink(missing_ok=True)  # a robot killed before it could remove it
        listener = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        try:
            listener.bind(os.fspath(self.path))
            os.chmod(self.path, 0o600)
            listener.listen(4)
            listener.settimeout(0.2)  # the accept thread checks for a close this often
        except OSError as error:
            listener.close()
            raise ControlLinkError(f"cannot listen on {self.path}: {error}") from error
        self._inode = self.path.stat().st_ino
        self._listener = listener
        self._thread = threading.Thread(target=self._accept_loop, name="control-link", daemon=True)
        self._thread.start()
        logger.info(
            "control link listening on %s (%s)",
            self.path,
            "credential required" if self.credential else "no credential: --insecure",
        )

    def close(self) -> None:
        """Stop listening, drop the peer, remove the socket if it is still this one's."""
        self._closing.set()
        if self._listener is not None:
            _listening(self.path)  # a knock wakes the accept thread at once
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        with self._lock:
            pending, self._pending = self._pending, None
        if pending is not None:
            pending[0].close()
        self._drop_peer(None)
        if self._listener is not None:
            self._listener.close()
            try:
                if self.path.stat().st_ino == self._inode:
                    self.path.unlink()
            except OSError:
                pass

    def __enter__(self) -> LinkServer:
        self.start()
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    @property
    def connected(self) -> bool:
        """A pattern generator is connected (or has just been authenticated)."""
        return self._peer is not None or self._pending is not None

    def live(self, within: float = 0.5) -> bool:
        """A pattern generator is connected and answered in the last ``within`` wall s (a
        stopped one is not waited for)."""
        return self._peer is not None and time.monotonic() - self._answered_at < within

    # --- the loop's calls ---------------------------------------------------------------

    def take(self) -> JointCommand | None:
        """The command the tick about to run executes: the answer to the state ``lag`` ticks
        before the last one sent, or None (not due, idle, or missed: `AnswerPipeline.take`).
        Reads what has arrived without waiting; installs a newly authenticated peer."""
        if self._pending is not None:
            self._install_pending()
        if self._peer is None:
            return None
        self._drain()
        return self.pipeline.take()

    def send_state(self, state: RobotState) -> bool:
        """Send ``state`` to the connected pattern generator; False when none (or its buffer
        is full: the state is dropped and counted, the tick never blocks)."""
        if self._pending is not None:
            self._install_pending()
        peer = self._peer
        if peer is None:
            return False
        try:
            peer.send(wire.encode_state(state))
            self.pipeline.sent(state.t)
            return True
        except BlockingIOError:
            self.dropped_states += 1
            return False
        except OSError as error:
            self._drop_peer(f"send failed: {error}")
            return False

    def wait_for_answer(self, timeout: float) -> bool:
        """Wait up to ``timeout`` wall s for the answer (a command or an idle frame) the next
        tick takes; True when it came (or none is due). Reads what has arrived first; a wait
        that polls counts as a late wait. Polls the socket on the caller's thread."""
        pipeline = self.pipeline
        if self._peer is not None:
            self._drain()
        if pipeline.answered():
            return True
        pipeline.waiting()
        deadline = time.monotonic() + timeout
        while not pipeline.answered():
            if self._peer is None:
                return False
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            self._poll.poll(left * 1e3)
            self._drain()
        return True

    # --- internals ----------------------------------------------------------------------

    def _drain(self) -> None:
        """Read every frame that has arrived into the pipeline."""
        peer = self._peer
        while peer is not None:
            try:
                frame = peer.recv(wire.MAX_FRAME)
            except BlockingIOError:
                return
            except OSError as error:
                self._drop_peer(f"receive failed: {error}")
                return
            if not frame:
                self._drop_peer("it closed the link")
                return
            self._on_frame(frame)

    def _on_frame(self, frame: bytes) -> None:
        try:
            kind = wire.frame_kind(frame)
            if kind == wire.COMMAND:
                command = wire.decode_command(frame)
                self.commands += 1
                self.pipeline.arrived(command.t, command)
                self._answered_at = time.monotonic()
            elif kind == wire.IDLE:
                self.pipeline.arrived(wire.decode_idle(frame), None)
                self._answered_at = time.monotonic()
            else:
                raise wire.FrameError(f"unexpected {wire.KIND_NAMES[kind]} frame")
        except wire.FrameError as error:
            self.rejections.reject(_WIRE_KEY, str(error))

    def _install_pending(self) -> None:
        with self._lock:
            pending, self._pending = self._pending, None
        if pending is None:
            return
        self._drop_peer(None)
        sock, pid = pending
        sock.setblocking(False)
        self._peer, self._peer_pid = sock, pid
        self._poll = select.poll()
        self._poll.register(sock, select.POLLIN | _DEAD)
        self.pipeline.reset()
        self._answered_at = time.monotonic()  # newly connected: wait for its first answers
        logger.info("pattern generator (pid %d) drives the robot over the control link", pid)

    def _drop_peer(self, why: str | None) -> None:
        with self._lock:
            peer, self._peer = self._peer, None
        if peer is None:
            return
        peer.close()
        self.pipeline.reset()
        if why is not None:
            logger.warning(
                "control link to the pattern generator (pid %d) lost (%s): commands over zenoh",
                self._peer_pid,
                why,
            )

    def _accept_loop(self) -> None:
        assert self._listener is not None
        while not self._closing.is_set():
            try:
                sock, _ = self._listener.accept()
            except TimeoutError:
                continue
            except OSError:
                if self._closing.is_set():
                    return
                time.sleep(0.1)
                continue
            if self._closing.is_set():  # the knock of close()
                sock.close()
                return
            try:
                self._admit(sock)
            except (OSError, wire.FrameError) as error:
                self._refuse(sock, 0, f"handshake failed: {error}", tell=False)

    def _admit(self, sock: socket.socket) -> None:
        """Authenticate a new peer and hand it to the loop, or refuse it (one log line)."""
        pid, uid, _gid = peer_credentials(sock)
        if uid != os.geteuid():
            self._refuse(sock, pid, f"uid {uid} is not the robot's ({os.geteuid()})")
            return
        sock.settimeout(HANDSHAKE_TIMEOUT_S)
        nonce = secrets.token_bytes(wire.NONCE_BYTES)
        sock.send(wire.encode_challenge(nonce, self.credential is not None))
        user, peer_nonce, mac = wire.decode_hello(sock.recv(wire.MAX_FRAME))
        if self.credential is not None:
            if user != wire.DRIVER_USER:
                self._refuse(sock, pid, f"user {user!r} may not drive the robot")
                return
            if not hmac.compare_digest(mac, _mac(self.credential, wire.HELLO_CONTEXT, nonce)):
                self._refuse(sock, pid, f"wrong credential for {user!r}")
                return
        with self._lock:
            busy = self._pending is not None or (self._peer is not None and _alive(self._peer))
            if not busy:
                # Installed before the welcome goes out: once welcomed, the peer's frames and
                # the loop's states must find each other.
                self._pending = (sock, pid)
                lag = self.pipeline.lag
                welcome = wire.encode_welcome(
                    lag, _mac(self.credential, wire.welcome_context(lag), peer_nonce)
                )
                try:
                    sock.send(welcome)
                except OSError:
                    self._pending = None
                    raise
                return
        self._refuse(sock, pid, f"already driven by the pattern generator of pid {self._peer_pid}")

    def _refuse(self, sock: socket.socket, pid: int, why: str, tell: bool = True) -> None:
        self.refused += 1
        logger.warning("control link: refused a peer (pid %d): %s", pid, why)
        if tell:
            with contextlib.suppress(OSError):
                sock.send(wire.encode_refused(why))
        sock.close()


def _alive(sock: socket.socket) -> bool:
    """The peer of ``sock`` has not hung up."""
    poller = select.poll()
    poller.register(sock, _DEAD)
    return not poller.poll(0)


def _listening(path: Path) -> bool:
    """Someone accepts connections on the socket at ``path``."""
    probe = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    try:
        probe.settimeout(0.5)
        probe.connect(os.fspath(path))
        return True
    except OSError:
        return False
    finally:
        probe.close()


class LinkClient:
    """The pattern generator's end: connects to the robot at ``path`` with ``credential`` (its
    bus password; None for ``--insecure``), receives states, sends commands.

    `connect` is cheap to call every loop: it tries at most every RECONNECT_S and logs only
    when the outcome changes. Every other call is for the service loop's thread. ``lag``: the
    robot's command lag (ticks), as its WELCOME said (0 before any).
    """

    def __init__(self, path: Path, credential: bytes | None) -> None:
        self.path = path
        self.credential = credential
        self.lag = 0
        self.rejections = RejectionLog(logger)
        self._sock: socket.socket | None = None
        self._poll = select.poll()
        self._next_try = 0.0
        self._last_failure: str | None = None

    @property
    def connected(self) -> bool:
        """The robot accepted this pattern generator and the link is up."""
        return self._sock is not None

    def connect(self) -> bool:
        """Connect and authenticate if due and not connected; whether the link is up."""
        if self._sock is not None:
            return True
        now = time.monotonic()
        if now < self._next_try:
            return False
        self._next_try = now + RECONNECT_S
        try:
            self._sock = self._handshake()
        except (OSError, wire.FrameError, ControlLinkError) as error:
            self._failed(str(error))
            return False
        self._poll = select.poll()
        self._poll.register(self._sock, select.POLLIN | _DEAD)
        self._last_failure = None
        logger.info("control link to the robot up on %s (command lag %d ticks): states and "
                    "commands bypass zenoh", self.path, self.lag)  # fmt: skip
        return True

    def _handshake(self) -> socket.socket:
        _check_length(self.path)
        directory = self.path.parent
        try:
            info = directory.stat()
        except FileNotFoundError:
            raise ControlLinkError(f"no robot listens on {self.path}") from None
        if info.st_uid != os.geteuid() or info.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
            raise ControlLinkError(f"{directory} is not private to this user: not connecting")
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        try:
            sock.settimeout(HANDSHAKE_TIMEOUT_S)
            try:
                sock.connect(os.fspath(self.path))
            except (FileNotFoundError, ConnectionRefusedError):
                raise ControlLinkError(f"no robot listens on {self.path}") from None
            _pid, uid, _gid = peer_credentials(sock)
            if uid != os.geteuid():
                raise ControlLinkError(f"the robot end belongs to uid {uid}: not connecting")
            nonce, required = wire.decode_challenge(self._recv_handshake(sock))
            if required and self.credential is None:
                raise ControlLinkError(
                    "the robot asks for the pattern generator's bus credential and this one "
                    "has none (--insecure, or no credentials in the state directory)"
                )
            mine = secrets.token_bytes(wire.NONCE_BYTES)
            mac = _mac(self.credential if required else None, wire.HELLO_CONTEXT, nonce)
            sock.send(wire.encode_hello(wire.DRIVER_USER, mine, mac))
            answer = self._recv_handshake(sock)
            if wire.frame_kind(answer) == wire.REFUSED:
                raise ControlLinkError(f"the robot refused: {wire.decode_refused(answer)}")
            lag, robot_mac = wire.decode_welcome(answer)
            if required and not hmac.compare_digest(
                robot_mac, _mac(self.credential, wire.welcome_context(lag), mine)
            ):
                raise ControlLinkError("the robot end does not hold the bus credential")
            sock.setblocking(False)
            self.lag = lag
            return sock
        except BaseException:
            sock.close()
            raise

    @staticmethod
    def _recv_handshake(sock: socket.socket) -> bytes:
        frame = sock.recv(wire.MAX_FRAME)
        if not frame:
            raise ControlLinkError("the robot closed the link during the handshake")
        return frame

    def _failed(self, why: str) -> None:
        if why != self._last_failure:
            logger.info("control link not up (%s): states and commands over zenoh", why)
        self._last_failure = why

    def wait(self, timeout: float) -> None:
        """Block up to ``timeout`` wall s until something arrives on the link."""
        if self._sock is not None:
            self._poll.poll(timeout * 1e3)

    def receive_states(self) -> list[RobotState]:
        """The states that have arrived, in order (bad frames refused and logged); a closed
        link is dropped (`connected` turns False)."""
        states: list[RobotState] = []
        while self._sock is not None:
            try:
                frame = self._sock.recv(wire.MAX_FRAME)
            except BlockingIOError:
                break
            except OSError as error:
                self._lost(f"receive failed: {error}")
                break
            if not frame:
                self._lost("the robot closed it")
                break
            try:
                states.append(wire.decode_state(frame))
            except wire.FrameError as error:
                self.rejections.reject(_WIRE_KEY, str(error))
        return states

    def send_command(self, command: JointCommand) -> bool:
        """Send ``command`` to the robot; False if the link is down (or its buffer full)."""
        return self._send(wire.encode_command(command))

    def send_idle(self, t: float) -> bool:
        """Tell the robot the state stamped ``t`` has no command (it need not wait)."""
        return self._send(wire.encode_idle(t))

    def _send(self, frame: bytes) -> bool:
        if self._sock is None:
            return False
        try:
            self._sock.send(frame)
            return True
        except BlockingIOError:
            return False
        except OSError as error:
            self._lost(f"send failed: {error}")
            return False

    def _lost(self, why: str) -> None:
        sock, self._sock = self._sock, None
        if sock is not None:
            sock.close()
            logger.warning("control link to the robot lost (%s): states and commands over zenoh",
                           why)  # fmt: skip
            self._next_try = 0.0  # a respawned robot is back within a second: try at once

    def close(self) -> None:
        """Close the link (the robot falls back to zenoh)."""
        sock, self._sock = self._sock, None
        if sock is not None:
            sock.close()
