"""Pelvis yaw of the walking pattern (rad, world frame), turned only while both feet are down.

The pelvis faces the circular mean of the two soles' yaws, but with `turn_in_double_support` it
is held through single support and blended (quintic) to the new mean over the double support
after touchdown: turning the upper body on one foot twists that foot on the ground (up to
50 deg under random steering).
"""

from __future__ import annotations

from planar import mean_yaw, wrap_angle
from services.pattern_generator.swing import quintic


class PelvisYaw:
    """Pelvis yaw (rad) tick by tick; `touchdown(k)` starts the blend to the new stance.

    yaw: the starting yaw. n_ds: ticks of double support (the blend's length).
    """

    def __init__(self, yaw: float, n_ds: int, turn_in_double_support: bool = True) -> None:
        self.last = yaw  # the yaw of the last tick
        self.n_ds = n_ds
        self.turn_in_double_support = turn_in_double_support
        self._from: float | None = None  # pelvis yaw at the last touchdown
        self._from_tick = 0

    def turn(self, dyaw: float) -> None:
        """The plan was carried by a rotation of `dyaw` rad (re-anchored on a measured sole):
        turn the held yaw and the blend's start with it, so the pelvis seen from the feet
        does not jump (held in the world, it turned against a slipped support foot by the
        slip in one tick: 0.025 rad at a three-step soak's fall, its whole body then spun)."""
        self.last = wrap_angle(self.last + dyaw)
        if self._from is not None:
            self._from = wrap_angle(self._from + dyaw)

    def touchdown(self, k: int) -> None:
        """A foot landed at tick `k`: blend from the yaw held so far."""
        self._from, self._from_tick = self.last, k

    def __call__(self, k: int, left_yaw: float, right_yaw: float, single_support: bool) -> float:
        """Pelvis yaw (rad) at the end of tick `k`, from the soles' yaws (rad) at that time."""
        target = mean_yaw(left_yaw, right_yaw)
        if self.turn_in_double_support:
            if single_support:
                target = self.last  # hold
            elif self._from is not None:
                w, _ = quintic((k + 1 - self._from_tick) / self.n_ds)
                target = wrap_angle(self._from + w * wrap_angle(target - self._from))
                if w >= 1.0:
                    self._from = None
        self.last = target
        return target
