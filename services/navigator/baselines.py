"""The paper's two baselines, exactly as printed: Neo et al. (1)-(4), Nishiwaki et al. (5)-(8).

Both alternate the feet; the caller says which foot steps. Neo's desired COM configuration is
the target itself (1)-(2); Nishiwaki's is the midpoint of the feet, as the paper assumes for it
(Sec. II.A). World frame, m and rad.
"""

from __future__ import annotations

from planar import Pose2, Stance, midpoint, other_side, wrap_angle
from services.navigator.milestone import Milestone
from services.navigator.overlap import FootOverlap
from services.navigator.params import NavigatorParams
from services.navigator.stance_check import step_is_feasible


def neo_step(
    params: NavigatorParams,
    stance: Stance,
    target: Pose2,
    swing: str,
    overlap: FootOverlap | None = None,
) -> Milestone:
    """COM first: the stepping foot mirrors the support foot through the target (1)-(4).

    The desired COM configuration is the target (1)-(2), whatever the feet: for a turn over
    pi/2 the circular mean of the feet's yaws is the target's yaw plus pi, not eq. (2)'s.
    """
    target = target.wrapped()
    support = stance.foot(other_side(swing))
    foot = Pose2(
        2.0 * target.x - support.x,  # (3)
        2.0 * target.y - support.y,
        wrap_angle(2.0 * target.theta - support.theta),  # (4)
    )
    return _milestone(params, stance, target, swing, foot, overlap, com=target)  # (1)-(2)


def nishiwaki_step(
    params: NavigatorParams,
    stance: Stance,
    target: Pose2,
    swing: str,
    overlap: FootOverlap | None = None,
) -> Milestone:
    """Feet first: the COM displacement becomes a stepping-foot displacement (5)-(8); the
    desired COM is the midpoint of the feet after the step (Sec. II.A's assumption)."""
    target = target.wrapped()
    support = stance.foot(other_side(swing))
    com = midpoint(stance.left, stance.right)  # d_C[i-1]
    w_c = 2.0 * params.p_fc[1]  # canonical sideward distance between the feet
    w = w_c if swing == "left" else -w_c  # (7)
    foot = Pose2(
        target.x - com.x + support.x,  # (5)
        2.0 * (target.y - com.y) + w + support.y,  # (6)
        wrap_angle(target.theta - com.theta + support.theta),  # (8)
    )
    return _milestone(params, stance, target, swing, foot, overlap)


def _milestone(
    params: NavigatorParams,
    stance: Stance,
    target: Pose2,
    swing: str,
    foot: Pose2,
    overlap: FootOverlap | None,
    com: Pose2 | None = None,
) -> Milestone:
    after = stance.with_foot(swing, foot)
    feasible = step_is_feasible(params, after, swing, overlap)
    if com is None:
        com = midpoint(after.left, after.right)
    return Milestone(swing, after, com, target, None, feasible)
