"""What the offline walker records: per tick, per landed step, and the walk's result.

World frame, m, rad and s of simulated time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from planar import Stance, wrap_angle
from planar import relative_pose as relative
from robot_sim.backend import Observation
from services.pattern_generator.config import PatternSample
from services.pattern_generator.footstep import Footstep, other_side, stance_from_soles


def measured_stance(obs: Observation) -> Stance:
    """The observation's soles as a Stance of Pose2 (x, y, yaw; world)."""
    return stance_from_soles(obs.left_sole, obs.right_sole)


@dataclass(frozen=True)
class TickRecord:
    """One tick: the plan sample, the command sent (rad) and what was measured after it."""

    sample: PatternSample
    q_cmd: np.ndarray
    obs: Observation


@dataclass(frozen=True)
class TouchdownRecord:
    """A landed step, measured one double support after touchdown.

    error: measured (landing foot in the measured support foot's frame) minus the milestone's
    (landing foot in its support foot's frame): dx, dy (m), dyaw (rad).
    """

    step_index: int
    t: float
    footstep: Footstep
    measured: Stance
    error: tuple[float, float, float]

    @property
    def position_error(self) -> float:
        """Horizontal landing error (m) in the support foot's frame."""
        return math.hypot(self.error[0], self.error[1])


@dataclass
class WalkResult:
    """A walk: its ticks, landed steps, the footsteps started, and what went wrong."""

    records: list[TickRecord] = field(default_factory=list)
    touchdowns: list[TouchdownRecord] = field(default_factory=list)
    footsteps: list[Footstep] = field(default_factory=list)
    fallen: bool = False
    ik_failures: int = 0
    deferred: int = 0  # milestones taken after a stop (they came too late to follow directly)
    refused: int = 0  # milestones too late to change the next step (it stayed as planned)

    @property
    def final(self) -> Observation:
        """The last observation of the walk."""
        return self.records[-1].obs

    @property
    def sim_time(self) -> float:
        """Simulated time (s) at the end of the walk."""
        return self.records[-1].obs.t if self.records else 0.0


def touchdown_record(index: int, obs: Observation, fs: Footstep) -> TouchdownRecord:
    """Step `index` (footstep `fs`) as it landed, from `obs`."""
    m = measured_stance(obs)
    sup = other_side(fs.swing)
    meas = relative(m.foot(fs.swing), m.foot(sup))
    plan = relative(fs.landing, fs.foot(sup))
    err = (meas.x - plan.x, meas.y - plan.y, wrap_angle(meas.theta - plan.theta))
    return TouchdownRecord(index, obs.t, fs, m, err)
