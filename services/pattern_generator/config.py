"""The pattern generator's settings and its output for one tick.

`PatternConfig`: step timing (s, on a tick grid of `dt`), geometry (m) and the preview-control
weights. `PatternSample`: the task-space targets of one tick, world frame, m and rad.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Literal, NamedTuple

from schemas.rates import JOINT_COMMAND_PERIOD_S, STEP_PERIOD_S
from services.pattern_generator.footstep import Side


@dataclass(frozen=True)
class PatternConfig:
    """Timing (s), geometry (m) and preview-control weights (Kajita 2003: Qe 1, R 1e-6)."""

    dt: float = JOINT_COMMAND_PERIOD_S
    step_time: float = STEP_PERIOD_S
    double_support_ratio: float = 0.2
    com_height: float = 0.26
    preview_time: float = 1.6
    step_height: float = 0.03
    zmp_offset: tuple[float, float] = (0.0, 0.0)  # (forward, inward) in the sole frame
    start_delay: float = 0.5  # standing time with the first step known before it starts
    settle_time: float = 0.2  # ZMP shift from the last support foot to the feet midpoint
    landing: Literal["world", "relative"] = "world"
    swing_feedback: bool = True  # correct the swing for the measured support-foot slip
    swing_feedback_limit: tuple[float, float] = (0.01, 0.05)  # largest correction (m, rad)
    pelvis_turn_in_double_support: bool = True  # see pelvis.PelvisYaw
    lock_time: float = 0.45  # the ZMP path into the next step is fixed this long before it
    qe: float = 1.0
    r: float = 1e-6
    ground_z: float = 0.0

    def ticks(self, seconds: float) -> int:
        """`seconds` as a whole number of ticks of `dt`, at least one."""
        return max(1, int(round(seconds / self.dt)))

    @cached_property  # frozen dataclass: computed once per config
    def n_step(self) -> int:
        """Ticks of one step (double then single support)."""
        return self.ticks(self.step_time)

    @cached_property  # frozen dataclass: computed once per config
    def n_ds(self) -> int:
        """Ticks of a step's double support (at least one tick of single support is left)."""
        return min(self.n_step - 1, self.ticks(self.step_time * self.double_support_ratio))

    @cached_property  # frozen dataclass: computed once per config
    def n_ss(self) -> int:
        """Ticks of a step's single support."""
        return self.n_step - self.n_ds


Phase = Literal["stand", "double", "single"]


class PatternSample(NamedTuple):
    """Targets for the end of this tick, t = (tick + 1) * dt; world frame, m and rad.

    A NamedTuple (immutable, like the frozen dataclass it was): one is built every 5 ms tick,
    and a frozen dataclass's field-by-field __init__ cost four times as much.
    """

    tick: int
    t: float
    phase: Phase
    support: Side | None  # support foot of the step in progress (None when standing)
    step_index: int  # index of the step in progress, or of the last one when standing; -1 before
    com: tuple[float, float, float]
    com_vel: tuple[float, float]
    zmp_ref: tuple[float, float]
    zmp: tuple[float, float]  # cart-table ZMP of the planned COM, eq. (8)
    pelvis_yaw: float
    left_sole: tuple[float, float, float, float]  # x, y, z, yaw
    right_sole: tuple[float, float, float, float]
    step_started: bool = False
    liftoff: bool = False
    touchdown: bool = False
    wants_milestone: bool = False
    anchor_correction: tuple[float, float, float] | None = None  # measured - planned support
