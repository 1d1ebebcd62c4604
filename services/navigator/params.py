"""Navigator parameters: the canonical offsets and the feasible landing area."""

from __future__ import annotations

import math
from dataclasses import dataclass

from planar import Pose2
from services.navigator.errors import ConfigError


def _check_range(name: str, bounds: tuple[float, float]) -> None:
    lo, hi = bounds
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ConfigError(f"{name}: bounds must be finite, got {bounds}")
    if not lo < hi:
        raise ConfigError(f"{name}: empty range, lower {lo} is not below upper {hi}")


# Lengths under this fraction of a step's scale (`NavigatorParams.step_scale`) are no motion.
LENGTH_FRACTION = 1e-8


@dataclass(frozen=True)
class LandingArea:
    """Box of feasible LEFT-foot poses in the RIGHT foot's frame (m, m, rad).

    The right foot's area in the left foot's frame is its mirror: (x, -y, -theta).
    """

    x: tuple[float, float]
    y: tuple[float, float]
    theta: tuple[float, float]

    def __post_init__(self) -> None:
        for name in ("x", "y", "theta"):
            _check_range(f"landing_area.{name}", getattr(self, name))
        if self.theta[0] < -math.pi or self.theta[1] > math.pi:
            raise ConfigError(f"landing_area.theta: must lie within [-pi, pi], got {self.theta}")

    def contains(self, left_in_right: Pose2, tol: float = 1e-9) -> bool:
        """True when the left foot's pose in the right foot's frame (m, rad) is in the box."""
        x, y, theta = left_in_right
        return (
            self.x[0] - tol <= x <= self.x[1] + tol
            and self.y[0] - tol <= y <= self.y[1] + tol
            and self.theta[0] - tol <= theta <= self.theta[1] + tol
        )

    def outside(self, left_in_right: Pose2, tol: float = 1e-9) -> list[str]:
        """The coordinates of a left-in-right pose beyond the box, e.g. ["y 0.35 > 0.16"]."""
        faults = []
        for name, value in zip(("x", "y", "theta"), left_in_right, strict=True):
            lo, hi = getattr(self, name)
            if value < lo - tol:
                faults.append(f"{name} {value:.6g} < {lo:.6g}")
            elif value > hi + tol:
                faults.append(f"{name} {value:.6g} > {hi:.6g}")
        return faults

    @property
    def size(self) -> float:
        """The box's smaller extent in x and y (m): the scale of one step."""
        return min(self.x[1] - self.x[0], self.y[1] - self.y[0])

    def margin(self, left_in_right: Pose2) -> float:
        """Smallest distance to a face of the box (negative outside); m and rad mixed."""
        x, y, theta = left_in_right
        return min(
            x - self.x[0],
            self.x[1] - x,
            y - self.y[0],
            self.y[1] - y,
            theta - self.theta[0],
            self.theta[1] - theta,
        )


@dataclass(frozen=True)
class FootShape:
    """Sole rectangle centred on the foot frame, length along the foot's x (m)."""

    length: float
    width: float

    def __post_init__(self) -> None:
        for name in ("length", "width"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"foot.{name}: must be a positive length in m, got {value}")


@dataclass(frozen=True)
class NavigatorParams:
    """Eq. (9)-(10) offsets and the feasible landing area.

    p_fc: offset from the COM to the LEFT foot in the body frame (m); theta_fb: body-to-left-foot
    yaw offset (rad). landing_area None is the unbounded area of the basic scheme (Sec. II.B);
    foot None disables the overlap test.
    """

    p_fc: tuple[float, float]
    theta_fb: float = 0.0
    landing_area: LandingArea | None = None
    foot: FootShape | None = None

    def __post_init__(self) -> None:
        values = (*self.p_fc, self.theta_fb)
        if len(self.p_fc) != 2 or not all(math.isfinite(v) for v in values):
            raise ConfigError(f"p_fc/theta_fb: must be finite, got {self.p_fc}, {self.theta_fb}")
        if math.hypot(*self.p_fc) == 0.0:
            raise ConfigError("p_fc: must not be zero, the feet would coincide")

    @property
    def yaw_radius(self) -> float:
        """Lever (m) that turns a yaw change into a displacement when comparing steps."""
        return math.hypot(*self.p_fc)

    @property
    def step_scale(self) -> float:
        """Length (m) of one step's scale: the landing area's smaller extent, or |p_fc| for the
        unbounded area. The navigator's length thresholds are fractions of it."""
        if self.landing_area is None:
            return self.yaw_radius
        return self.landing_area.size

    @property
    def length_tol(self) -> float:
        """Lengths (m) under LENGTH_FRACTION of `step_scale` are no motion: a step that moves a
        foot less is no step, and the canonical stance needs more clearance than this."""
        return LENGTH_FRACTION * self.step_scale
