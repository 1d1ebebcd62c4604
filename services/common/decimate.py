"""Which robot states go into the decimated view (`railstep/robot/view`): pure, no clock.

The rule is on robot time, so the robot, a replay of an old recording and a test all pick the
same states: a state is in the view when it is the first one in a new period of
`ROBOT_VIEW_PERIOD_S` s (the view is thus at most one period behind the full stream), or when
robot time went back (a robot reset starts the view afresh).
"""

from __future__ import annotations

import math

from schemas import ROBOT_VIEW_PERIOD_S


class ViewDecimator:
    """`due(t)`: whether the state at robot time `t` (s) is published in the view; period_s: the
    view's period (s of robot time, > 0)."""

    def __init__(self, period_s: float = ROBOT_VIEW_PERIOD_S) -> None:
        if not period_s > 0:
            raise ValueError(f"period_s must be > 0, got {period_s}")
        self.period_s = period_s
        self._last_bucket: int | None = None

    def due(self, t: float) -> bool:
        """True for the first state of each period of robot time, and after time went back."""
        # A hair of slack: t = k * period (summed 5 ms ticks) may land just below the boundary.
        bucket = math.floor(t / self.period_s + 1e-6)
        if self._last_bucket is not None and self._last_bucket == bucket:
            return False
        self._last_bucket = bucket
        return True
