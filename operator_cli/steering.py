"""Pacing a streamed stick: when an operator input publishes a Steer (pure, no clock).

Shared by the hold-to-walk keyboard and the joystick. The stick is the body-frame Steer of
schemas (x forward, y left, yaw counter-clockwise, each a fraction in [-1, 1]). While it is
off centre it goes out at once when it changes (at most STEER_MAX_RATE_HZ) and again every
STEER_REPEAT_PERIOD_S, well inside the navigator's STEER_TIMEOUT_S; when it comes back to
centre one centred Steer goes out at once (the navigator stops on it), then nothing.
Times ``now`` are the caller's monotonic clock (s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from schemas import STEER_MAX_RATE_HZ, STEER_TIMEOUT_S, Steer

STEER_REPEAT_PERIOD_S = 0.1
"""A held stick is sent again this often (s): five times per STEER_TIMEOUT_S."""
MIN_STEER_INTERVAL_S = 1.0 / STEER_MAX_RATE_HZ
"""Shortest time between two off-centre Steers (s): the schema's rate bound."""
assert STEER_REPEAT_PERIOD_S < STEER_TIMEOUT_S / 2  # a lost message must not stop the robot


@dataclass(frozen=True)
class Stick:
    """A stick position: x forward, y left, yaw counter-clockwise, fractions in [-1, 1]."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0

    def __post_init__(self) -> None:
        for name in ("x", "y", "yaw"):
            value = getattr(self, name)
            if not math.isfinite(value):
                raise ValueError(f"stick {name} must be finite, got {value}")
            # Clamped, and -0.0 made 0.0: a centred stick compares equal to CENTRE.
            object.__setattr__(self, name, max(-1.0, min(1.0, value)) + 0.0)

    @property
    def centred(self) -> bool:
        """True when every axis is zero: the stick is released."""
        return self.x == 0.0 and self.y == 0.0 and self.yaw == 0.0

    def scaled(self, factor: float) -> Stick:
        """This stick with every axis times ``factor`` (clamped to [-1, 1])."""
        return Stick(self.x * factor, self.y * factor, self.yaw * factor)

    def message(self, t: float, source: str) -> Steer:
        """The Steer for this stick, stamped ``t`` (s, sender's wall clock)."""
        return Steer(t=t, x=self.x, y=self.y, yaw=self.yaw, source=source)


CENTRE = Stick()
"""The released stick."""


class SteerStream:
    """Decides when the wanted stick is published; ``poll`` says what to send now."""

    def __init__(self) -> None:
        self.wanted = CENTRE
        self._sent: Stick | None = None  # last stick published, None before the first
        self._sent_at = -math.inf

    @property
    def sent(self) -> Stick | None:
        """The last stick published (None before the first)."""
        return self._sent

    def want(self, stick: Stick) -> None:
        """The stick the operator holds now; ``poll`` publishes it when due."""
        self.wanted = stick

    def stopped(self) -> None:
        """A stop went out (the caller sends its centred Steer): nothing more is due."""
        self.wanted = CENTRE
        self._sent = CENTRE

    def due_at(self) -> float | None:
        """When ``poll`` will have something to send (monotonic s), None if never by itself."""
        wanted, sent = self.wanted, self._sent
        if wanted == (CENTRE if sent is None else sent):
            return None if wanted.centred else self._sent_at + STEER_REPEAT_PERIOD_S
        if wanted.centred:
            return -math.inf  # a release goes out at once, whatever the rate bound
        return self._sent_at + MIN_STEER_INTERVAL_S

    def poll(self, now: float) -> Stick | None:
        """The stick to publish at ``now`` (it is then counted as sent), or None."""
        due = self.due_at()
        if due is None or now < due:
            return None
        self._sent, self._sent_at = self.wanted, now
        return self.wanted
