"""The summary of a simulated walk, computed from the MEASURED robot states alone (the same
numbers anyone can recompute from the MCAP's `railstep/robot/state` and milestones)."""

from __future__ import annotations

import math
from typing import Any

from planar import Stance, canonical_stance, midpoint, wrap_angle
from schemas import RobotState
from services.navigator.milestone import Milestone
from services.navigator.scenario import PlannedScenario
from services.pattern_generator.footstep import stance_from_soles


def measured_stance(state: RobotState) -> Stance:
    """The measured soles of a robot state as a Stance (x, y, yaw; world)."""
    return stance_from_soles(state.left_foot, state.right_foot)


class SummaryCollector:
    """Collects what the summary needs while the walk runs."""

    def __init__(self, scenario: PlannedScenario) -> None:
        self.scenario = scenario
        self.milestones: dict[int, Milestone] = {}
        self.min_base_height = math.inf
        self.ticks_without_contact = 0
        self.fallen = False
        self.last: RobotState | None = None

    def on_milestone(self, i: int, milestone: Milestone) -> None:
        """Milestone `i` was sent."""
        self.milestones[i] = milestone

    def on_state(self, state: RobotState) -> None:
        """One measured robot state (m, world)."""
        self.min_base_height = min(self.min_base_height, state.base[2])
        if not (state.contacts.left or state.contacts.right):
            self.ticks_without_contact += 1
        self.fallen = self.fallen or state.fallen
        self.last = state

    def summary(self, result, wall_s: float) -> dict[str, Any]:
        """result: the walk's WalkResult (touchdowns measured one double support after)."""
        params = self.scenario.params
        final = measured_stance(self.last)
        goal_target = self.scenario.targets[-1]
        goal = canonical_stance(goal_target, params.p_fc, params.theta_fb)
        com = midpoint(final.left, final.right)
        relative = [td.error for td in result.touchdowns]
        world = [world_error(td) for td in result.touchdowns]
        sim_s = self.last.t
        return {
            "steps": len(result.footsteps),
            "falls": int(self.fallen),
            "touchdown_error_step_mm": _max(1e3 * math.hypot(e[0], e[1]) for e in relative),
            "touchdown_error_step_deg": _max(math.degrees(abs(e[2])) for e in relative),
            "touchdown_error_world_mm": _max(1e3 * e[0] for e in world),
            "touchdown_error_world_deg": _max(math.degrees(e[1]) for e in world),
            "final_com_error_mm": 1e3 * math.hypot(com.x - goal_target.x, com.y - goal_target.y),
            "final_com_error_deg": math.degrees(abs(wrap_angle(com.theta - goal_target.theta))),
            "final_stance_error_mm": 1e3
            * max(
                math.hypot(final.left.x - goal.left.x, final.left.y - goal.left.y),
                math.hypot(final.right.x - goal.right.x, final.right.y - goal.right.y),
            ),
            "final_stance_error_deg": math.degrees(
                max(
                    abs(wrap_angle(final.left.theta - goal.left.theta)),
                    abs(wrap_angle(final.right.theta - goal.right.theta)),
                )
            ),  # fmt: skip
            "min_base_height_m": self.min_base_height,
            "ticks_without_contact": self.ticks_without_contact,
            "sim_time_s": sim_s,
            "wall_time_s": wall_s,
            "real_time_factor": sim_s / wall_s if wall_s > 0 else math.inf,
        }


def world_error(touchdown) -> tuple[float, float]:
    """Landing foot measured vs its milestone pose, in the world: (m, rad)."""
    side = touchdown.footstep.swing
    planned = touchdown.footstep.left if side == "left" else touchdown.footstep.right
    landed = touchdown.measured.left if side == "left" else touchdown.measured.right
    return (math.hypot(landed.x - planned.x, landed.y - planned.y),
            abs(wrap_angle(landed.theta - planned.theta)))  # fmt: skip


def _max(values) -> float:
    return max(values, default=0.0)


def format_summary(s: dict[str, Any]) -> str:
    """The summary as four lines of text (mm, deg, s)."""
    return "\n".join([
        f"steps {s['steps']}   falls {s['falls']}   ticks without ground contact "
        f"{s['ticks_without_contact']}",
        f"touchdown error, step to step: {s['touchdown_error_step_mm']:.2f} mm "
        f"{s['touchdown_error_step_deg']:.2f} deg;  in world: {s['touchdown_error_world_mm']:.2f} "
        f"mm {s['touchdown_error_world_deg']:.2f} deg",
        f"final COM error {s['final_com_error_mm']:.1f} mm {s['final_com_error_deg']:.2f} deg;"
        f"  stance vs canonical of the last target {s['final_stance_error_mm']:.1f} mm "
        f"{s['final_stance_error_deg']:.2f} deg",
        f"min base height {s['min_base_height_m']:.3f} m   simulated {s['sim_time_s']:.2f} s in "
        f"{s['wall_time_s']:.2f} s wall: {s['real_time_factor']:.1f}x real time",
    ])  # fmt: skip
