"""The control link: the robot <-> pattern generator hot path without the router, byte by byte.

When the robot and the pattern generator run on one host they exchange each tick's RobotState
and its answering JointCommand over a unix-domain ``SOCK_SEQPACKET`` socket (one datagram per
frame, boundaries kept, in order) instead of through the zenoh router; everything else still
goes over the bus. The robot listens, the pattern generator connects
(``services.common.control_link``). This module is the wire format, defined once: fixed
little-endian ``struct`` layouts, each frame starting with the version byte and a kind byte.

Frames (``<`` little-endian; ``d`` float64, ``I`` uint32, ``Q`` uint64, ``B`` uint8):

- CHALLENGE robot -> PG on accept: flags B (bit 0: a credential is required), nonce 32 bytes.
- HELLO PG -> robot: user 32 bytes (UTF-8, NUL padded), its nonce 32 bytes, mac 32 bytes =
  HMAC-SHA256(the PG's bus password, HELLO_CONTEXT + robot nonce); zeros without a credential.
- WELCOME robot -> PG: lag B (the robot's command lag in ticks, see the pipeline below), mac 32
  bytes = HMAC-SHA256(password, WELCOME_CONTEXT + lag byte + PG nonce), so the pattern
  generator knows it drives the robot of its bus, at that lag (zeros without a credential).
- REFUSED robot -> PG: why, UTF-8 (the only variable-length frame, at most MAX_REASON bytes).
- STATE robot -> PG, each tick: t d (robot s), base 6d [x, y, z m, roll, pitch, yaw rad],
  left_foot 4d and right_foot 4d [x, y, z m, yaw rad], cop 2d [x, y m] (zeros when none),
  step I, flags B (bit 0 left contact, 1 right contact, 2 cop present, 3 fallen, 4 walking,
  5 holding): the RobotState of ``railstep/robot/state``, world frame.
- COMMAND PG -> robot: t d (the robot time of the state it answers), positions 12d (rad, in
  schemas.JOINT_NAMES order), seq Q, step I, flags B (bit 0 walking):
  the JointCommand of ``railstep/joint/command``.
- IDLE PG -> robot: t d: the state stamped t was handled and has no command (robot fallen,
  waiting for the watchdog's hold): a lockstep robot need not wait for one.

The pipeline (the robot's ``--command-lag L``, 0 <= L <= MAX_COMMAND_LAG_TICKS ticks): the
pattern generator answers every STATE, in the order sent, none skipped, with one COMMAND or one
IDLE frame stamped with that state's t (robot time names the state: it rises by one tick per
state). The robot's tick after it sent state k executes exactly the answer to state k - L
(L = 0: strict lockstep), waiting up to its ``--command-wait`` for it, never an older or a newer
one; an answer that has not come by then is missed (the robot keeps its last command, and its
watchdog stands it after ``--command-timeout``) and dropped when it comes. So a command executes
L ticks (L x 5 ms of robot time) after the state it answers, no more, no less, and the
pattern generator computes while the robot steps whenever L >= 1. So the pattern generator,
told L in the WELCOME, answers state k with its pattern L ticks ahead of the state's time and
its measured pelvis extrapolated as far: the command is the one for the tick that executes
it. The robot counts and prints at exit: the ticks that had an answer due, those that
executed it, the waits, the misses, the late answers and the superseded ones (answers passed
over: 0 while the contract is kept).

Decoding refuses a frame of another version, an unknown kind, the wrong length or a
non-finite number with FrameError; what it returns is validated by the same pydantic models
as the bus messages.
"""

from __future__ import annotations

import math
import struct
from typing import Final

from pydantic import ValidationError

from schemas import rates
from schemas.errors import MessageError
from schemas.messages import JOINT_COUNT, Contacts, JointCommand, RobotState

VERSION: Final = 2  # 2: the WELCOME carries the command lag

# Frame kinds (the second byte).
CHALLENGE: Final = 1
HELLO: Final = 2
WELCOME: Final = 3
REFUSED: Final = 4
STATE: Final = 5
COMMAND: Final = 6
IDLE: Final = 7
KIND_NAMES: Final = {
    CHALLENGE: "challenge",
    HELLO: "hello",
    WELCOME: "welcome",
    REFUSED: "refused",
    STATE: "state",
    COMMAND: "command",
    IDLE: "idle",
}

NONCE_BYTES: Final = 32
MAC_BYTES: Final = 32
USER_BYTES: Final = 32
MAX_REASON: Final = 200
CREDENTIAL_REQUIRED: Final = 0x01
HELLO_CONTEXT: Final = b"railstep control link v2 hello"
WELCOME_CONTEXT: Final = b"railstep control link v2 welcome"

#: The user whose bus password opens the link: only the pattern generator drives the robot
#: (as only it may put ``railstep/joint/command`` under the router's ACL).
DRIVER_USER: Final = "pattern-generator"

#: Frames per second each way: one state and one answer per 5 ms tick of robot time.
RATE_HZ: Final = rates.JOINT_COMMAND_RATE_HZ

#: The largest command lag (ticks) the robot accepts: a command then executes at most 20 ms of
#: robot time after the state it answers.
MAX_COMMAND_LAG_TICKS: Final = 4

#: The socket's directory inside the state directory (mode 0700; the socket 0600).
SOCKET_SUBDIR: Final = "control-link"

_HEADER = struct.Struct("<BB")
_CHALLENGE = struct.Struct(f"<BBB{NONCE_BYTES}s")
_HELLO = struct.Struct(f"<BB{USER_BYTES}s{NONCE_BYTES}s{MAC_BYTES}s")
_WELCOME = struct.Struct(f"<BBB{MAC_BYTES}s")
_STATE = struct.Struct("<BBd6d4d4d2dIB")
_COMMAND = struct.Struct(f"<BBd{JOINT_COUNT}dQIB")
_IDLE = struct.Struct("<BBd")

#: The largest frame (bytes): a receive buffer this big never truncates a valid one.
MAX_FRAME: Final = (
    max(s.size for s in (_CHALLENGE, _HELLO, _WELCOME, _STATE, _COMMAND, _IDLE)) + MAX_REASON
)

_LEFT, _RIGHT, _COP, _FALLEN, _WALKING, _HOLDING = (1 << k for k in range(6))
_STATE_FLAGS = _LEFT | _RIGHT | _COP | _FALLEN | _WALKING | _HOLDING


class FrameError(MessageError):
    """A control-link frame that cannot be decoded: why, in the message."""


def frame_kind(frame: bytes) -> int:
    """The kind byte of ``frame``; FrameError if it is too short, of another version, or of
    no known kind."""
    if len(frame) < _HEADER.size:
        raise FrameError(f"truncated frame of {len(frame)} bytes")
    version, kind = _HEADER.unpack_from(frame)
    if version != VERSION:
        raise FrameError(f"frame of version {version}, this link speaks version {VERSION}")
    if kind not in KIND_NAMES:
        raise FrameError(f"frame of unknown kind {kind}")
    return kind


def _unpack(layout: struct.Struct, kind: int, frame: bytes) -> tuple:
    if frame_kind(frame) != kind:
        raise FrameError(f"expected a {KIND_NAMES[kind]} frame, got {KIND_NAMES[frame[1]]}")
    if len(frame) != layout.size:
        raise FrameError(f"{KIND_NAMES[kind]} frame of {len(frame)} bytes, expected {layout.size}")
    return layout.unpack(frame)[2:]


def _finite(values: tuple, what: str) -> None:
    if not all(map(math.isfinite, values)):
        raise FrameError(f"{what} frame with a non-finite number")


# --- handshake ------------------------------------------------------------------------------


def encode_challenge(nonce: bytes, credential_required: bool) -> bytes:
    """The robot's first frame: its nonce (NONCE_BYTES) and whether it wants a credential."""
    return _CHALLENGE.pack(VERSION, CHALLENGE, CREDENTIAL_REQUIRED * credential_required, nonce)


def decode_challenge(frame: bytes) -> tuple[bytes, bool]:
    """(nonce, credential required) of a CHALLENGE frame."""
    flags, nonce = _unpack(_CHALLENGE, CHALLENGE, frame)
    return nonce, bool(flags & CREDENTIAL_REQUIRED)


def encode_hello(user: str, nonce: bytes, mac: bytes) -> bytes:
    """The pattern generator's answer: its bus user, its own nonce, its mac of the challenge."""
    name = user.encode()
    if len(name) > USER_BYTES:
        raise ValueError(f"user name {user!r} longer than {USER_BYTES} bytes")
    return _HELLO.pack(VERSION, HELLO, name, nonce, mac)


def decode_hello(frame: bytes) -> tuple[str, bytes, bytes]:
    """(user, nonce, mac) of a HELLO frame."""
    user, nonce, mac = _unpack(_HELLO, HELLO, frame)
    try:
        return user.rstrip(b"\0").decode(), nonce, mac
    except UnicodeDecodeError:
        raise FrameError("hello frame with a user name that is not UTF-8") from None


def welcome_context(lag: int) -> bytes:
    """What the WELCOME's mac covers besides the pattern generator's nonce: the lag too."""
    return WELCOME_CONTEXT + bytes((lag,))


def encode_welcome(lag: int, mac: bytes) -> bytes:
    """The robot's acceptance: its command lag (ticks), its mac of `welcome_context(lag)` and
    the pattern generator's nonce."""
    if not 0 <= lag <= MAX_COMMAND_LAG_TICKS:
        raise ValueError(f"command lag {lag} outside 0..{MAX_COMMAND_LAG_TICKS} ticks")
    return _WELCOME.pack(VERSION, WELCOME, lag, mac)


def decode_welcome(frame: bytes) -> tuple[int, bytes]:
    """(command lag in ticks, mac) of a WELCOME frame."""
    lag, mac = _unpack(_WELCOME, WELCOME, frame)
    if lag > MAX_COMMAND_LAG_TICKS:
        raise FrameError(f"welcome frame with a command lag of {lag} ticks")
    return lag, mac


def encode_refused(reason: str) -> bytes:
    """The robot's refusal, its reason cut to MAX_REASON bytes."""
    return _HEADER.pack(VERSION, REFUSED) + reason.encode()[:MAX_REASON]


def decode_refused(frame: bytes) -> str:
    """The reason of a REFUSED frame."""
    if frame_kind(frame) != REFUSED:
        raise FrameError("expected a refused frame")
    return frame[_HEADER.size :].decode(errors="replace")


# --- per tick -------------------------------------------------------------------------------


def encode_state(state: RobotState) -> bytes:
    """A RobotState as a STATE frame (exact: float64 throughout)."""
    cop = state.cop
    flags = (
        _LEFT * state.contacts.left
        | _RIGHT * state.contacts.right
        | _COP * (cop is not None)
        | _FALLEN * state.fallen
        | _WALKING * state.walking
        | _HOLDING * state.holding
    )
    return _STATE.pack(
        VERSION, STATE, state.t, *state.base, *state.left_foot, *state.right_foot,
        *(cop or (0.0, 0.0)), state.step, flags,
    )  # fmt: skip


def decode_state(frame: bytes) -> RobotState:
    """The RobotState of a STATE frame; FrameError if the frame is bad."""
    values = _unpack(_STATE, STATE, frame)
    numbers, step, flags = values[:-2], values[-2], values[-1]
    _finite(numbers, "state")
    if flags & ~_STATE_FLAGS:
        raise FrameError(f"state frame with unknown flags {flags:#x}")
    t, base, left, right, cop = (
        numbers[0], numbers[1:7], numbers[7:11], numbers[11:15], numbers[15:17],
    )  # fmt: skip
    try:
        return RobotState(
            t=t,
            base=base,
            left_foot=left,
            right_foot=right,
            contacts=Contacts(left=bool(flags & _LEFT), right=bool(flags & _RIGHT)),
            cop=cop if flags & _COP else None,
            fallen=bool(flags & _FALLEN),
            step=step,
            walking=bool(flags & _WALKING),
            holding=bool(flags & _HOLDING),
        )
    except ValidationError as error:
        raise FrameError(f"state frame refused: {error.errors()[0]['msg']}") from None


def encode_command(command: JointCommand) -> bytes:
    """A JointCommand as a COMMAND frame (its positions in its names' order)."""
    return _COMMAND.pack(
        VERSION, COMMAND, command.t, *command.positions, command.seq, command.step,
        int(command.walking),
    )  # fmt: skip


def decode_command(frame: bytes) -> JointCommand:
    """The JointCommand of a COMMAND frame (positions in schemas.JOINT_NAMES order);
    FrameError if the frame is bad."""
    values = _unpack(_COMMAND, COMMAND, frame)
    numbers, seq, step, flags = values[:-3], values[-3], values[-2], values[-1]
    _finite(numbers, "command")
    if flags & ~1:
        raise FrameError(f"command frame with unknown flags {flags:#x}")
    try:
        return JointCommand(
            t=numbers[0],
            positions=numbers[1:],
            seq=seq,
            step=step,
            walking=bool(flags),
        )
    except ValidationError as error:
        raise FrameError(f"command frame refused: {error.errors()[0]['msg']}") from None


def encode_idle(t: float) -> bytes:
    """An IDLE frame: the state stamped ``t`` (robot s) was handled, no command answers it."""
    return _IDLE.pack(VERSION, IDLE, t)


def decode_idle(frame: bytes) -> float:
    """The robot time (s) an IDLE frame answers; FrameError if bad."""
    (t,) = _unpack(_IDLE, IDLE, frame)
    if not math.isfinite(t) or t < 0:
        raise FrameError("idle frame with a bad time")
    return t
