"""Swing-foot trajectory: quintic in x, y, yaw and a sin^2 bump in z.

Both profiles start and end with zero velocity, so the foot lifts off and lands at rest and
reaches the landing pose exactly at the end of single support.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from planar import Pose2, wrap_angle


def quintic(tau: float) -> tuple[float, float]:
    """Minimum-jerk blend s(tau) in [0, 1] and ds/dtau: zero velocity and acceleration at ends."""
    tau = min(1.0, max(0.0, tau))
    t2 = tau * tau
    s = t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2)
    ds = 30.0 * t2 * (1.0 - tau) ** 2
    return s, ds


@dataclass(frozen=True)
class SwingTrajectory:
    """Sole of the swing foot from `start` to `end` in `duration` s, lifted by `height` m.

    `ground_z` is the sole height on the ground (m). Frame: world.
    """

    start: Pose2
    end: Pose2
    duration: float
    height: float
    ground_z: float = 0.0
    # The landing pose and the moves (m, rad; yaw the short way) `sample` blends, worked out
    # once for the ticks of a whole swing.
    _moves: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        s, e = self.start, self.end
        moves = (e.x - s.x, e.y - s.y, wrap_angle(e.theta - s.theta), wrap_angle(e.theta))
        object.__setattr__(self, "_moves", moves)

    def sample(self, t: float) -> tuple[float, float, float, float]:
        """Sole (x, y, z, yaw) at time t (s) since liftoff; clamped outside [0, duration]."""
        tau = min(1.0, max(0.0, t / self.duration))
        if tau >= 1.0:  # land exactly on the target, no rounding left in the yaw sum
            return self.end.x, self.end.y, self.ground_z, self._moves[3]
        t2 = tau * tau
        s = t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2)  # quintic(tau)
        start = self.start
        dx, dy, dyaw, _ = self._moves
        z = self.ground_z + self.height * math.sin(math.pi * tau) ** 2
        return start.x + s * dx, start.y + s * dy, z, wrap_angle(start.theta + s * dyaw)

    def velocity(self, t: float) -> tuple[float, float, float, float]:
        """d/dt of `sample` (m/s, rad/s)."""
        tau = min(1.0, max(0.0, t / self.duration))
        _, ds = quintic(tau)
        k = ds / self.duration
        dyaw = wrap_angle(self.end.theta - self.start.theta)
        dz = self.height * math.pi * math.sin(2.0 * math.pi * tau) / self.duration
        return (
            k * (self.end.x - self.start.x),
            k * (self.end.y - self.start.y),
            dz,
            k * dyaw,
        )


def corrected_swing(
    swing: SwingTrajectory,
    t: float,
    planned_support: Sequence[float],
    measured_support: Sequence[float],
    limit: tuple[float, float],
) -> tuple[float, float, float, float]:
    """Swing sole command (x, y, z, yaw; world) at t s after liftoff, for a slipped support.

    The joints realise the swing sole RELATIVE to the support sole, so if the support foot has
    slipped (measured != planned, both (x, y, yaw)) the foot would land off its world target by
    the slip. The command is re-expressed from the measured support sole, blended in with the
    swing's own quintic so it starts at zero and never jumps.

    The correction is clamped to `limit` (m, rad): it is meant for the millimetre slips that
    decide the landing accuracy. A large slip (a support foot spinning) must not be chased:
    twisting the legs further apart would spin it more.
    """
    x, y, z, yaw = swing.sample(t)
    # compose(planned, relative_pose((x, y, yaw), measured)), written out (planar's formulas).
    mx, my, myaw = measured_support[0], measured_support[1], measured_support[2]
    px, py, pyaw = planned_support[0], planned_support[1], planned_support[2]
    c, s = math.cos(-myaw), math.sin(-myaw)
    lx, ly = x - mx, y - my
    lx, ly = c * lx - s * ly, s * lx + c * ly
    c, s = math.cos(pyaw), math.sin(pyaw)
    cx, cy = px + (c * lx - s * ly), py + (s * lx + c * ly)
    cyaw = wrap_angle(pyaw + wrap_angle(yaw - myaw))
    dx, dy, dyaw = cx - x, cy - y, wrap_angle(cyaw - yaw)
    lim_xy, lim_yaw = limit
    norm = math.hypot(dx, dy)
    if norm > lim_xy:
        dx, dy = dx * lim_xy / norm, dy * lim_xy / norm
    dyaw = max(-lim_yaw, min(lim_yaw, dyaw))
    w, _ = quintic(t / swing.duration)
    return x + w * dx, y + w * dy, z, wrap_angle(yaw + w * dyaw)
