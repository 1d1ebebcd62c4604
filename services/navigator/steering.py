"""The stick of the paper's Fig. 7 as a target: a body-frame displacement of the desired COM.

Pure: no Zenoh, no clock. `stick_scale` derives, from the navigator's parameters, the largest
COM displacement along each body axis (and the largest body turn) per step that the landing
area allows at the canonical stance; `steer_target` displaces a COM configuration by a stick
(each axis a fraction in [-1, 1] of those maxima), which is the target the navigator walks to.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from planar import Pose2, canonical_stance, compose
from services.navigator.errors import ConfigError
from services.navigator.overlap import FootOverlap
from services.navigator.params import NavigatorParams
from services.navigator.stance_check import step_is_feasible

# Displacements are searched on a grid this fine over their range, then bisected to SCALE_TOL:
# a feasible set that is not an interval is taken up to its first gap (every smaller stick works).
SCALE_SAMPLES = 512
SCALE_TOL = 1e-9  # m or rad


@dataclass(frozen=True)
class StickScale:
    """What a full stick means, per direction: the largest COM displacement (m) forward,
    backward, left and right and the largest body turn (rad) counter-clockwise and clockwise,
    all in the body frame, per step from the canonical stance."""

    forward: float
    backward: float
    left: float
    right: float
    ccw: float
    cw: float


def stick_scale(params: NavigatorParams) -> StickScale:
    """The maxima a stick axis is a fraction of, from the landing area at the canonical stance.

    Derivation. Stand in the canonical stance of a COM configuration C (eq. 9-10) and move the
    target to C' = C displaced by `a` along one body axis only (x, y, or a turn about z). The
    rail of eq. (14)-(19) then runs from C to C'; its end (s = 1) is the canonical stance of C'.
    The first step reaches the END of the rail, i.e. puts its foot exactly where the canonical
    stance of C' wants it, iff the canonical foot of C' for that side lies in the feasible
    landing area of the other foot (still at its canonical place for C) and clears its sole;
    the second step then squares up into the canonical stance of C' (always feasible, the area
    holds the canonical stance). The maximum for a direction is the largest `a` for which some
    foot can so lead, for every displacement from 0 to `a` (the first gap ends the search).
    For the box of `LandingArea` (left foot in the right foot's frame, mirrored for the right),
    p_fc = (0, p) and theta_fb = 0 this is x_hi forward, -x_lo backward and y_hi - 2 p
    sideways; the turn is bounded by the box's yaw, by y_lo as the turning foot comes closer
    to the other (its centre at y = p (1 + cos a)) and by the soles' clearance. The robot's:
    0.086 m forward, 0.052 m back, 0.057 m sideways, 0.452 rad (the soles' clearance binds).
    Larger targets are still safe (the rail is clipped by eq. 22); a full stick is the largest
    one the method walks without clipping.

    ConfigError for an unbounded landing area: a stick is a fraction of nothing there.
    """
    area = params.landing_area
    if area is None:
        raise ConfigError("steering needs a bounded landing area: the stick scales with it")
    overlap = FootOverlap(params.foot) if params.foot is not None else None
    reach = 2.0 * math.hypot(*params.p_fc) + max(map(abs, (*area.x, *area.y)))

    def largest(displace: Callable[[float], Pose2], cap: float) -> float:
        return _largest_leading_step(params, overlap, displace, cap)

    return StickScale(
        forward=largest(lambda a: Pose2(a, 0.0, 0.0), reach),
        backward=largest(lambda a: Pose2(-a, 0.0, 0.0), reach),
        left=largest(lambda a: Pose2(0.0, a, 0.0), reach),
        right=largest(lambda a: Pose2(0.0, -a, 0.0), reach),
        ccw=largest(lambda a: Pose2(0.0, 0.0, a), math.pi),
        cw=largest(lambda a: Pose2(0.0, 0.0, -a), math.pi),
    )


def _largest_leading_step(
    params: NavigatorParams,
    overlap: FootOverlap | None,
    displace: Callable[[float], Pose2],
    cap: float,
) -> float:
    """The largest a in [0, cap] such that every displacement up to `a` has a leading foot."""
    origin = Pose2(0.0, 0.0, 0.0)
    here = canonical_stance(origin, params.p_fc, params.theta_fb)

    def leads(a: float) -> bool:
        there = canonical_stance(displace(a), params.p_fc, params.theta_fb)
        return any(
            step_is_feasible(params, here.with_foot(side, there.foot(side)), side, overlap)
            for side in ("left", "right")
        )

    good = 0.0
    for k in range(1, SCALE_SAMPLES + 1):
        a = cap * k / SCALE_SAMPLES
        if not leads(a):
            bad = a
            break
        good = a
    else:
        return cap
    while bad - good > SCALE_TOL:
        mid = 0.5 * (good + bad)
        good, bad = (mid, bad) if leads(mid) else (good, mid)
    return good


def stick_displacement(scale: StickScale, x: float, y: float, yaw: float) -> Pose2:
    """The body-frame displacement (m, m, rad) of a stick: each axis (in [-1, 1]) times the
    maximum of its direction (positive x forward, y left, yaw counter-clockwise)."""
    return Pose2(
        x * (scale.forward if x >= 0.0 else scale.backward),
        y * (scale.left if y >= 0.0 else scale.right),
        yaw * (scale.ccw if yaw >= 0.0 else scale.cw),
    )


def steer_target(com: Pose2, scale: StickScale, x: float, y: float, yaw: float) -> Pose2:
    """The target of a stick (the paper's mapping): the COM configuration `com` (world frame)
    displaced by the stick in its own body frame; the yaw is wrapped to (-pi, pi]."""
    return compose(com, stick_displacement(scale, x, y, yaw))
