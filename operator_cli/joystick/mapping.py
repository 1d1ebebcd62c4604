"""Joystick axes and buttons -> a body-frame stick and stops (pure, no clock).

Axes are read as fractions of AXIS_MAX, with a dead zone around the centre (a worn stick
rests a few percent off) and the rest rescaled so the output still reaches 1. Linux reports
a stick pushed up or left as negative, so by default every mapped axis is flipped: up is
forward (+x), left is +y, the turning stick's left is counter-clockwise (+yaw).

Safety habits: the stick must pass through the centre before it steers (at start, where an
off-centre stick would otherwise walk the robot away at once, and after the stop button);
the stop button sends a StopCommand (and a centred Steer). Times ``now`` are the shell's
monotonic clock (s), stamps ``t`` its wall clock (s).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from operator_cli.joystick.events import AXIS_MAX, JsEvent
from operator_cli.steering import CENTRE, SteerStream, Stick
from schemas import STEER_KEY, STOP_KEY, StopCommand
from schemas.messages import Message

STICK_AXES = ("x", "y", "yaw")
DEFAULT_AXES = {"x": 1, "y": 0, "yaw": 3}
"""Left stick vertical, left stick horizontal, right stick horizontal (xpad and most pads)."""
DEFAULT_FLIP = frozenset(STICK_AXES)
DEFAULT_DEAD_ZONE = 0.1
MAX_DEAD_ZONE = 0.9
DEFAULT_STOP_BUTTON = 0
"""The south face button (A on an Xbox pad, cross on a PlayStation one)."""


@dataclass(frozen=True)
class JoystickMapping:
    """Which joystick axis drives each stick axis, which are flipped, the dead zone (a
    fraction of full travel), and the stop button's number."""

    axes: dict[str, int] = field(default_factory=lambda: dict(DEFAULT_AXES))
    flip: frozenset[str] = DEFAULT_FLIP
    dead_zone: float = DEFAULT_DEAD_ZONE
    stop_button: int = DEFAULT_STOP_BUTTON

    def __post_init__(self) -> None:
        if set(self.axes) != set(STICK_AXES):
            raise ValueError(f"axes must map exactly {STICK_AXES}, got {sorted(self.axes)}")
        numbers = list(self.axes.values())
        if any(not 0 <= n <= 255 for n in numbers) or len(set(numbers)) != len(numbers):
            raise ValueError(f"axis numbers must be distinct, in 0..255, got {self.axes}")
        if not self.flip <= set(STICK_AXES):
            raise ValueError(f"flip names stick axes {STICK_AXES}, got {sorted(self.flip)}")
        if not 0.0 <= self.dead_zone <= MAX_DEAD_ZONE:
            raise ValueError(f"dead zone must be in [0, {MAX_DEAD_ZONE}], got {self.dead_zone}")
        if not 0 <= self.stop_button <= 255:
            raise ValueError(f"stop button must be in 0..255, got {self.stop_button}")


def axis_fraction(value: int, dead_zone: float) -> float:
    """A raw axis value as a fraction in [-1, 1]: 0 inside the dead zone, rescaled outside."""
    fraction = max(-1.0, min(1.0, value / AXIS_MAX))
    magnitude = abs(fraction)
    if magnitude <= dead_zone:
        return 0.0
    scaled = (magnitude - dead_zone) / (1.0 - dead_zone)
    return scaled if fraction > 0 else -scaled


@dataclass
class JoystickCore:
    """The joystick operator's state: axis values, the stop latch and the Steer stream."""

    mapping: JoystickMapping = field(default_factory=JoystickMapping)
    source: str = "joystick"
    raw: dict[int, int] = field(default_factory=dict)  # axis number -> last raw value
    latched: bool = True  # steering waits for the stick to pass through the centre
    steers_sent: int = 0
    stops_sent: int = 0
    stream: SteerStream = field(default_factory=SteerStream)

    def stick(self) -> Stick:
        """The stick the mapped axes stand for now (dead zone and flips applied)."""
        values = {}
        for name, number in self.mapping.axes.items():
            fraction = axis_fraction(self.raw.get(number, 0), self.mapping.dead_zone)
            values[name] = -fraction if name in self.mapping.flip else fraction
        return Stick(**values)

    def on_event(self, event: JsEvent, t: float, now: float) -> list[tuple[str, Message]]:
        """React to one event; what to publish now, in order."""
        if event.is_button:
            if event.number == self.mapping.stop_button and event.value and not event.initial:
                return self.stop(t, "joystick stop button")
            return self._send_due(t, now)
        if event.is_axis:
            # The driver's initial state only records where the stick rests; a change
            # unlatches when the stick was centred before it or is centred after it.
            if self.latched and not event.initial and self.stick().centred:
                self.latched = False
            self.raw[event.number] = event.value
            stick = self.stick()
            if self.latched and not event.initial and stick.centred:
                self.latched = False
            if not self.latched:
                self.stream.want(stick)
        return self._send_due(t, now)

    def tick(self, t: float, now: float) -> list[tuple[str, Message]]:
        """What is due at ``now`` without an event: the held stick again."""
        return self._send_due(t, now)

    def due_at(self) -> float | None:
        """When ``tick`` next has something to send (monotonic s); None: not by itself."""
        return self.stream.due_at()

    def stop(self, t: float, reason: str) -> list[tuple[str, Message]]:
        """A StopCommand and a centred Steer; the stick steers again once it has been back
        to the centre."""
        # Then a centred stick: the navigator ignores a stick held through a stop until it
        # is released; this core holds the stick off itself until it has been centred.
        self.latched = True
        self.stream.stopped()
        self.stops_sent += 1
        self.steers_sent += 1
        return [
            (STOP_KEY, StopCommand(t=t, source=self.source, reason=reason)),
            (STEER_KEY, CENTRE.message(t, self.source)),
        ]

    def _send_due(self, t: float, now: float) -> list[tuple[str, Message]]:
        stick = self.stream.poll(now)
        if stick is None:
            return []
        self.steers_sent += 1
        return [(STEER_KEY, stick.message(t, self.source))]
