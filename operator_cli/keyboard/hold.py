"""Hold-to-walk keys, as ROS's ``teleop_twist_keyboard`` lays them out (pure, no clock).

A held key is a held stick: its Steer goes out while the key's repeats keep arriving and a
centred Steer goes out ``key_timeout_s`` after the last one (a terminal reports presses,
never releases). ``k`` and space stop (a StopCommand and a centred Steer), and so does any
key bound to nothing else. The stick is the body-frame Steer of schemas (x forward, y left,
yaw counter-clockwise, fractions of the largest step), scaled by the speed; times ``now``
are the shell's monotonic clock (s), stamps ``t`` its wall clock (s).

::

    u i o      forward-left-turn  forward  forward-right-turn
    j k l      turn left          stop     turn right
    m , .      back-right-turn    back     back-left-turn
    shift (U I O / J K L / M < >): the same rows, sideways instead of turning
"""

from __future__ import annotations

from dataclasses import dataclass, field

from operator_cli.keyboard.core import OperatorView, Reaction
from operator_cli.steering import CENTRE, SteerStream, Stick
from schemas import STEER_KEY

# teleop_twist_keyboard's moveBindings: key -> (x, y, yaw) of a full stick.
HOLD_MOVES: dict[str, tuple[int, int, int]] = {
    "u": (1, 0, 1),
    "i": (1, 0, 0),
    "o": (1, 0, -1),
    "j": (0, 0, 1),
    "l": (0, 0, -1),
    "m": (-1, 0, -1),
    ",": (-1, 0, 0),
    ".": (-1, 0, 1),
    # Shift: holonomic, sideways instead of turning.
    "U": (1, 1, 0),
    "I": (1, 0, 0),
    "O": (1, -1, 0),
    "J": (0, 1, 0),
    "L": (0, -1, 0),
    "M": (-1, 1, 0),
    "<": (-1, 0, 0),
    ">": (-1, -1, 0),
    # Arrows, for those who reach for them.
    "UP": (1, 0, 0),
    "DOWN": (-1, 0, 0),
    "LEFT": (0, 0, 1),
    "RIGHT": (0, 0, -1),
}
STOP_KEYS = frozenset({"k", "K", " "})
QUIT_KEYS = frozenset({"q", "\x03", "\x04"})  # q, Ctrl-C, Ctrl-D (keyboard mode: bytes)
FASTER_KEYS = frozenset({"+", "="})  # '=' is the unshifted '+'
SLOWER_KEYS = frozenset({"-", "_"})
HELP_KEYS = frozenset({"?"})

DEFAULT_KEY_TIMEOUT_S = 0.5
"""A held key counts as released this long after its last repeat (s), as teleop's
``key_timeout``: longer than the usual 30-40 ms between repeats and than most terminals'
first-repeat delay."""
MAX_KEY_TIMEOUT_S = 0.6
"""The most a release may lag the last repeat (s)."""
MIN_KEY_TIMEOUT_S = 0.1
"""Below this, the gaps between a key's repeats would read as releases (s)."""

SPEED_INCREMENT = 0.1
"""+/- change the speed by this fraction of the largest step."""
MIN_SPEED = 0.1
MAX_SPEED = 1.0
DEFAULT_SPEED = 0.5


def stick_for(token: str, speed: float) -> Stick | None:
    """The stick a held key stands for at ``speed`` (fraction), None if it is no move key."""
    move = HOLD_MOVES.get(token)
    if move is None:
        return None
    x, y, yaw = move
    return Stick(x, y, yaw).scaled(speed)


@dataclass
class HoldCore(OperatorView):
    """The hold-to-walk operator: streams the held key's stick, stops on its release."""

    speed: float = DEFAULT_SPEED
    key_timeout_s: float = DEFAULT_KEY_TIMEOUT_S
    held: str | None = None  # the key held now (the last move key), None when released
    held_since: float = 0.0  # shell's monotonic clock (s): the held key's last repeat
    steers_sent: int = 0
    stream: SteerStream = field(default_factory=SteerStream)

    def __post_init__(self) -> None:
        if not MIN_SPEED <= self.speed <= MAX_SPEED:
            raise ValueError(f"speed must be in [{MIN_SPEED}, {MAX_SPEED}], got {self.speed}")
        if not MIN_KEY_TIMEOUT_S <= self.key_timeout_s <= MAX_KEY_TIMEOUT_S:
            raise ValueError(
                f"key timeout must be in [{MIN_KEY_TIMEOUT_S}, {MAX_KEY_TIMEOUT_S}] s, "
                f"got {self.key_timeout_s}"
            )

    @property
    def stick(self) -> Stick:
        """The stick the operator holds now (centred when no key is held)."""
        return self.stream.wanted

    def press(self, token: str, t: float, now: float) -> Reaction:
        """React to one key token (a press or one of its repeats) at ``now``."""
        stick = stick_for(token, self.speed)
        if stick is not None:
            if token != self.held:
                self.notice = f"walking ({token!r} held)"
            self.held, self.held_since = token, now
            self.stream.want(stick)
            return self._send_due(t, now)
        if token in QUIT_KEYS:
            return self.quit(t)
        if token in FASTER_KEYS or token in SLOWER_KEYS:
            return self._change_speed(
                SPEED_INCREMENT if token in FASTER_KEYS else -SPEED_INCREMENT, t, now
            )
        if token in HELP_KEYS:
            return self.toggle_help()
        reason = "operator stop key" if token in STOP_KEYS else f"operator key {token!r}"
        return self._stop(t, reason)

    def tick(self, t: float, now: float) -> Reaction:
        """At ``now`` without a key: release a key whose repeats stopped, repeat a held stick."""
        if self.held is not None and now - self.held_since >= self.key_timeout_s:
            self.notice = f"released {self.held!r}: centred stick sent"
            self.held = None
            self.stream.want(CENTRE)
        return self._send_due(t, now)

    def due_at(self) -> float | None:
        """When ``tick`` next has something to do (monotonic s); None: not by itself."""
        dues = [self.stream.due_at()]
        if self.held is not None:
            dues.append(self.held_since + self.key_timeout_s)
        return min((due for due in dues if due is not None), default=None)

    def _change_speed(self, delta: float, t: float, now: float) -> Reaction:
        speed = round(min(MAX_SPEED, max(MIN_SPEED, self.speed + delta)), 3)
        bound = " (limit)" if speed == self.speed else ""
        self.speed = speed
        self.notice = f"speed {self.speed:.1f}{bound}"
        if self.held is not None:
            self.stream.want(stick_for(self.held, self.speed) or CENTRE)
        return self._send_due(t, now)

    def _send_due(self, t: float, now: float) -> Reaction:
        stick = self.stream.poll(now)
        if stick is None:
            return Reaction()
        self.steers_sent += 1
        return Reaction(((STEER_KEY, stick.message(t, self.source)),))

    def _stop(self, t: float, reason: str) -> Reaction:
        # The StopCommand, then a centred stick: the navigator ignores a stick held through a
        # stop until it is released, and this operator's next key is a fresh press.
        self.held = None
        self.stream.stopped()
        stop = super()._stop(t, reason)
        self.steers_sent += 1
        return Reaction((*stop.messages, (STEER_KEY, CENTRE.message(t, self.source))), stop.quit)
