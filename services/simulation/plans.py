"""Hand-made footstep plans (tests, bench, demos): world frame, m and rad.

Each plan starts from a stance and alternates feet; the last step brings the feet back
side by side in the canonical stance of the final body pose (feet at +-half_width).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from planar import Pose2, Stance, compose, midpoint
from services.pattern_generator.footstep import Footstep, Side, other_side

HALF_WIDTH = 0.044  # m, the railstep humanoid's hip half-width


def body_of(stance: Stance) -> Pose2:
    """Body pose of a stance: midpoint of the soles, mean yaw."""
    return midpoint(stance.left, stance.right)


def canonical(body: Pose2, half_width: float = HALF_WIDTH) -> Stance:
    """Soles side by side under `body`."""
    return Stance(compose(body, (0.0, half_width, 0.0)), compose(body, (0.0, -half_width, 0.0)))


def from_stances(start: Stance, stances: Sequence[Stance]) -> list[Footstep]:
    """Footsteps between successive stances; each must move exactly one foot."""
    steps: list[Footstep] = []
    prev = start
    for st in stances:
        moved = [s for s in ("left", "right") if tuple(st.foot(s)) != tuple(prev.foot(s))]
        if len(moved) != 1:
            raise ValueError(f"each stance must move one foot, moved {moved}")
        steps.append(Footstep(moved[0], Pose2(*st.left), Pose2(*st.right)))  # type: ignore[arg-type]
        prev = st
    return steps


def body_path(
    start: Stance,
    increments: Sequence[tuple[float, float, float]],
    first: Side = "left",
    half_width: float = HALF_WIDTH,
) -> list[Footstep]:
    """Each step moves the body by an increment (dx, dy, dyaw in the body frame) and puts the
    swing foot under the new body; feet alternate starting with `first`; a closing step."""
    body = body_of(start)
    feet = {"left": Pose2(*start.left), "right": Pose2(*start.right)}
    steps: list[Footstep] = []
    side: Side = first
    for inc in increments:
        body = compose(body, inc)
        feet[side] = canonical(body, half_width).foot(side)
        steps.append(Footstep(side, feet["left"], feet["right"]))
        side = other_side(side)
    feet[side] = canonical(body, half_width).foot(side)
    steps.append(Footstep(side, feet["left"], feet["right"]))
    return steps


def straight(
    start: Stance, n: int, stride: float, half_width: float = HALF_WIDTH
) -> list[Footstep]:
    """n steps along the body heading, each foot `stride` m ahead of the other (negative:
    backwards), then the closing step; n + 1 footsteps."""
    incs = [(stride / 2, 0.0, 0.0)] + [(stride, 0.0, 0.0)] * (n - 1) if n else []
    return body_path(start, incs, "left", half_width)


def sideways(
    start: Stance, n_pairs: int, dy: float, half_width: float = HALF_WIDTH
) -> list[Footstep]:
    """Lateral walk: the leading foot steps out by |dy|, the trailing one follows; dy > 0 left."""
    lead: Side = "left" if dy > 0 else "right"
    return _lead_and_follow(start, (0.0, dy, 0.0), n_pairs, lead, half_width)


def turn_in_place(
    start: Stance, angle: float, max_step: float = 0.3, half_width: float = HALF_WIDTH
) -> list[Footstep]:
    """Turn by `angle` (rad, positive CCW) about the body centre: the foot on the turning side
    opens by one increment, the other closes; increments of at most `max_step` rad."""
    n = max(1, math.ceil(abs(angle) / max_step))
    lead: Side = "left" if angle > 0 else "right"
    return _lead_and_follow(start, (0.0, 0.0, angle / n), n, lead, half_width)


def _lead_and_follow(
    start: Stance,
    increment: tuple[float, float, float],
    n: int,
    lead: Side,
    half_width: float,
) -> list[Footstep]:
    """n times: the body moves by `increment` (dx, dy, dyaw in the body frame), the `lead`
    foot steps to its canonical place under the new body, then the other foot follows."""
    body = body_of(start)
    stances: list[Stance] = []
    st = start
    for _ in range(n):
        body = compose(body, increment)
        target = canonical(body, half_width)
        st = st._replace(**{lead: target.foot(lead)})
        stances.append(st)
        st = target
        stances.append(st)
    return from_stances(start, stances)


def pivot_turn(
    start: Stance, angle: float, n: int, pivot: Side = "left", half_width: float = HALF_WIDTH
) -> list[Footstep]:
    """Pivot turns: the pivot foot turns in place by angle/n (same position, new yaw), then the
    other foot steps to the canonical stance of the pivot -- as the navigator's escape does."""
    d = angle / n
    st = start
    stances: list[Stance] = []
    sign = 1.0 if pivot == "left" else -1.0
    for _ in range(n):
        p = st.foot(pivot)
        p = Pose2(p.x, p.y, math.remainder(p.theta + d, 2 * math.pi))
        st = st._replace(**{pivot: p})
        stances.append(st)
        other = compose(p, (0.0, -sign * 2.0 * half_width, 0.0))
        st = st._replace(**{other_side(pivot): other})
        stances.append(st)
    return from_stances(start, stances)
