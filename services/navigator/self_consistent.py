"""The self-consistent navigation of COM and feet: Sec. II.B, Sec. III and Algorithm 1."""

from __future__ import annotations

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

# A stance this close to the target's canonical stance is in it (m, rad).
ARRIVAL_TOL = 1e-9
# A rail parameter at or below this is the "zero" of Sec. III's deadlock.
S_EPS = 1e-9
# Two candidate COM displacements this close are a tie (m).
TIE_TOL = 1e-9
# A step that moves the foot less than this is no step (m, with yaw as arc).
MOVE_EPS = 1e-12


@dataclass(frozen=True)
class Candidate:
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

    arrival_tol (m, rad): a stance this close to the target's canonical stance is in it; the
    live service, fed measured feet, uses millimetres. sides: the feet allowed to step (the
    service keeps the foot it already announced when a new target replans a step).
    """
    target = target.wrapped()
    com = midpoint(stance.left, stance.right)
    goal = canonical_stance(target, params.p_fc, params.theta_fb)
    # Line 1, as NOTES.md reads it: done when both feet stand in the target's canonical stance.
    if poses_close(stance.left, goal.left, arrival_tol) and poses_close(
        stance.right, goal.right, arrival_tol
    ):
        return Milestone(None, stance, com, target, None, True)
    rail = VirtualRail(com, target)  # (14)-(15) from the current desired COM
    candidates = [
        c
        for side in sides
        if (c := _candidate(params, rail, side, stance, com, overlap)) is not None
        and c.s > S_EPS
        and _moves(c, stance, params)
    ]
    escape = not candidates
    if escape:  # deadlock: neither foot advances along the rail (Sec. III)
        candidates = _escape_candidates(params, stance, target, com, overlap, sides)
    best = _judge_stepping_foot(candidates, com, target, params)
    return Milestone(
        best.side, stance.with_foot(best.side, best.foot), best.com, target, best.s, True, escape
    )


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


def _moves(candidate: Candidate, stance: Stance, params: NavigatorParams) -> bool:
    return pose_distance(candidate.foot, stance.foot(candidate.side), params.yaw_radius) > MOVE_EPS


def _escape_candidates(
    params: NavigatorParams,
    stance: Stance,
    target: Pose2,
    com: Pose2,
    overlap: FootOverlap | None,
    sides: tuple[str, ...] = SIDES,
) -> list[Candidate]:
    """Restart the rail at the canonical COM of each pivot foot, eq. (23)-(26)."""
    found = []
    for pivot in (other_side(side) for side in sides):
        start = canonical_com_of_pivot(stance.foot(pivot), pivot, params.p_fc, params.theta_fb)
        rail = VirtualRail(start, target)
        candidate = _candidate(params, rail, other_side(pivot), stance, com, overlap)
        if candidate is not None and _moves(candidate, stance, params):
            found.append(candidate)
    if not found:
        raise DeadlockError(
            f"no escape from the deadlock at stance {stance} towards {target}: the landing area "
            "must hold the canonical stance in its interior"
        )
    return found


def _judge_stepping_foot(
    candidates: list[Candidate], com: Pose2, target: Pose2, params: NavigatorParams
) -> Candidate:
    """JudgeIfLeftFootStep: the candidate that moves the COM configuration farthest."""
    best = max(candidates, key=lambda c: c.displacement)
    tied = [c for c in candidates if best.displacement - c.displacement <= TIE_TOL]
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
