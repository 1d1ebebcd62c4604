"""The self-consistent navigation of COM and feet: Sec. II.B, Sec. III and Algorithm 1."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from planar import (
    SIDES,
    Pose2,
    Stance,
    canonical_com_of_pivot,
    canonical_stance,
    midpoint,
    other_side,
    pose_distance,
    poses_close,
    relative_pose,
)
from services.navigator.errors import DeadlockError
from services.navigator.feasible import largest_feasible_s
from services.navigator.milestone import Milestone
from services.navigator.overlap import FootOverlap
from services.navigator.params import NavigatorParams
from services.navigator.rail import VirtualRail
from services.navigator.stance_check import coordinate_rounding, step_is_feasible

# A stance this close to the target's canonical stance is in it (m, rad); at least the length
# tolerance (`length_tolerance`).
ARRIVAL_TOL = 1e-9
# A rail parameter at or below this is the "zero" of Sec. III's deadlock; on a rail so long that
# it would already be a real stride, the length tolerance along the rail instead.
S_EPS = 1e-9
# Two candidate COM displacements this close are a tie (m); at least the length tolerance.
TIE_TOL = 1e-9


@dataclass(frozen=True)
class Candidate:
    """One candidate step: swing side, path parameter s, landing foot and COM (world),
    displacement."""

    side: str
    s: float
    foot: Pose2
    com: Pose2
    displacement: float


def self_consistent_step(
    params: NavigatorParams,
    stance: Stance,
    target: Pose2,
    overlap: FootOverlap | None = None,
    *,
    arrival_tol: float = ARRIVAL_TOL,
    sides: tuple[str, ...] = SIDES,
) -> Milestone:
    """One call of Algorithm 1 from any stance (the robot's measured one included).

    stance, target: world frame (m, rad). overlap: the sole test the rail search honours (None:
    soles ignored); the milestone's `feasible` is checked against `params.foot` either way.
    arrival_tol (m, rad): a stance this close to the target's canonical stance is in it; the
    live service, fed measured feet, uses millimetres. sides: the feet allowed to step (the
    service keeps the foot it already announced when a new target replans a step).
    """
    target = target.wrapped()
    com = midpoint(stance.left, stance.right)  # (12)-(13) of the previous step
    goal = canonical_stance(target, params.p_fc, params.theta_fb)
    tol = length_tolerance(params, (*stance, target))
    arrival = max(arrival_tol, tol)
    # Line 1, as NOTES.md reads it: done when both feet stand in the target's canonical stance.
    if poses_close(stance.left, goal.left, arrival) and poses_close(
        stance.right, goal.right, arrival
    ):
        return Milestone(None, stance, com, target, None, True)
    rail = VirtualRail(com, target)  # (14)-(15) from the current desired COM
    s_zero = rail_zero(rail, params, tol)
    candidates = [
        c
        for side in sides
        if (c := _candidate(params, rail, side, stance, com, overlap)) is not None
        and c.s > s_zero
        and _moves(c, stance, tol)
    ]
    escape = not candidates
    if escape:  # deadlock: neither foot advances along the rail (Sec. III)
        candidates = _escape_candidates(params, stance, target, com, overlap, tol, sides)
    best = _judge_stepping_foot(candidates, com, target, params, max(TIE_TOL, tol))
    after = stance.with_foot(best.side, best.foot)
    if overlap is None and params.foot is not None:
        overlap = FootOverlap(params.foot)  # the search ignored the soles; the flag does not
    feasible = step_is_feasible(params, after, best.side, overlap)
    return Milestone(best.side, after, best.com, target, best.s, feasible, escape)


def length_tolerance(params: NavigatorParams, poses: Sequence[Pose2]) -> float:
    """Lengths (m) below which the feet do not move: `params.length_tol` (a fraction of the
    step's scale), or the rounding of world coordinates as large as `poses` when coarser."""
    return max(params.length_tol, coordinate_rounding(poses))


def rail_zero(rail: VirtualRail, params: NavigatorParams, tol: float) -> float:
    """The largest s that is still "zero" on this rail (Sec. III): S_EPS, or on a rail longer
    than tol / S_EPS the s that advances its COM by `tol` metres (relative to its length)."""
    length = rail.length(params.yaw_radius)
    return S_EPS if length * S_EPS <= tol else tol / length


def _candidate(
    params: NavigatorParams,
    rail: VirtualRail,
    side: str,
    stance: Stance,
    com: Pose2,
    overlap: FootOverlap | None,
) -> Candidate | None:
    support = stance.foot(other_side(side))
    s = largest_feasible_s(rail, side, support, params, overlap)  # (22)
    if s is None:
        return None
    foot = rail.foot(side, s, params.p_fc, params.theta_fb)  # (20)-(21)
    new_com = midpoint(foot, support)  # (12)-(13)
    return Candidate(side, s, foot, new_com, pose_distance(new_com, com, params.yaw_radius))


def _moves(candidate: Candidate, stance: Stance, tol: float) -> bool:
    """The candidate moves its foot by more than `tol` in x, y (m) or yaw (rad): the measure of
    the arrival test, so that feet that cannot move are feet that have arrived."""
    return not poses_close(candidate.foot, stance.foot(candidate.side), tol)


def _escape_candidates(
    params: NavigatorParams,
    stance: Stance,
    target: Pose2,
    com: Pose2,
    overlap: FootOverlap | None,
    tol: float,
    sides: tuple[str, ...] = SIDES,
) -> list[Candidate]:
    """Restart the rail at the canonical COM of each pivot foot, eq. (23)-(26)."""
    found = []
    for pivot in (other_side(side) for side in sides):
        start = canonical_com_of_pivot(stance.foot(pivot), pivot, params.p_fc, params.theta_fb)
        rail = VirtualRail(start, target)
        candidate = _candidate(params, rail, other_side(pivot), stance, com, overlap)
        if candidate is not None and _moves(candidate, stance, tol):
            found.append(candidate)
    if not found:
        raise DeadlockError(
            f"no escape from the deadlock at stance {stance} towards {target}: the landing area "
            "must hold the canonical stance in its interior"
        )
    return found


def _judge_stepping_foot(
    candidates: list[Candidate], com: Pose2, target: Pose2, params: NavigatorParams, tie: float
) -> Candidate:
    """JudgeIfLeftFootStep: the candidate that moves the COM configuration farthest; COM
    displacements within `tie` m are a tie."""
    best = max(candidates, key=lambda c: c.displacement)
    tied = [c for c in candidates if best.displacement - c.displacement <= tie]
    if len(tied) > 1:
        preferred = target_side(com, target)
        return next(c for c in tied if c.side == preferred)
    return best


def target_side(com: Pose2, target: Pose2) -> str:
    """The side the target lies on, or failing that turns to, seen from the COM (NOTES.md)."""
    seen = relative_pose(target, com)
    if abs(seen.y) > TIE_TOL:
        return "left" if seen.y > 0.0 else "right"
    if abs(seen.theta) > TIE_TOL:
        return "left" if seen.theta > 0.0 else "right"
    return "left"
