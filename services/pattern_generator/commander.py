"""Joint commander: a pattern sample (task space, world frame) -> 12 joint targets (rad).

The pattern generator's tick core (`generator.py`) knows nothing of the robot; this module is
where the railstep humanoid comes in: its whole-body IK (`robot_sim.kinematics`) and its
nominal COM height.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robot_sim.kinematics import (
    NOMINAL_COM_HEIGHT,
    TaskSpaceTarget,
    UnreachableError,
    solve_whole_body_floats,
)
from services.pattern_generator.config import PatternConfig, PatternSample

#: COM-target correction per metre of pelvis tracking error (see JointCommander): 0.5 kept a
#: PyBullet robot steered by random targets up where 0 let one in six fall within 40 s.
PELVIS_GAIN = 0.5


def default_config(**overrides: Any) -> PatternConfig:
    """PatternConfig for the railstep humanoid (its nominal COM height, m), with overrides."""
    return PatternConfig(**{"com_height": NOMINAL_COM_HEIGHT, **overrides})


def task_space_target(sample: PatternSample) -> TaskSpaceTarget:
    """The robot's IK target for one pattern sample (world frame, m and rad)."""
    return TaskSpaceTarget(sample.com, sample.pelvis_yaw, sample.left_sole, sample.right_sole)


class JointCommander:
    """Pattern sample -> 12 joint targets (rad) by the robot's whole-body IK.

    Warm start: the pelvis guess is the last pelvis moved by the COM change divided by the
    COM-per-pelvis ratio (~0.8), so most ticks converge on the first evaluation. tol (m) is the
    COM error accepted: 0.1 mm is far below what 5 ms position servos track.
    An unreachable or non-converging target keeps the previous command (counted in `failures`).
    Plain floats throughout (`solve_whole_body_floats`): NumPy's per-call cost on 3-vectors
    was most of a tick's.
    """

    def __init__(
        self, tol: float = 1e-4, com_per_pelvis: float = 0.8, pelvis_gain: float = 0.0
    ) -> None:
        self.tol = tol
        self.com_per_pelvis = com_per_pelvis
        self.pelvis_gain = pelvis_gain
        self._pelvis: tuple[float, float, float] | None = None  # last solution (m, world)
        self._com: tuple[float, float, float] | None = None
        self._q: tuple[float, ...] | None = None
        self._corr = (0.0, 0.0)  # COM correction of the last command (m)
        self.failures = 0
        self.iterations = 0

    def __call__(self, sample: PatternSample, base: tuple[float, ...] | None = None) -> np.ndarray:
        """Joint targets (rad) for `sample`, as an array; see `joint_targets`."""
        return np.array(self.joint_targets(sample, base))

    def joint_targets(
        self, sample: PatternSample, base: tuple[float, ...] | None = None
    ) -> tuple[float, ...]:
        """Joint targets (rad, `model.JOINT_NAMES` order) for `sample`. base: the measured
        pelvis (x, y, z, roll, pitch, yaw; world, m and rad); with `pelvis_gain` > 0 the COM
        target moves by gain x (commanded - measured pelvis, horizontally) so the servos' lag
        and a body tipping over are pushed back.

        Raises UnreachableError (a ValueError) only when no previous command can be kept.
        """
        target = self._with_pelvis_feedback(task_space_target(sample), base)
        guess = None
        if self._pelvis is not None and self._com is not None:
            c, p, c0, k = target.com, self._pelvis, self._com, self.com_per_pelvis
            guess = (p[0] + (c[0] - c0[0]) / k, p[1] + (c[1] - c0[1]) / k,
                     p[2] + (c[2] - c0[2]) / k)  # fmt: skip
        try:
            q, pelvis, com, iterations = solve_whole_body_floats(target, guess, tol=self.tol)
        except (UnreachableError, ValueError):
            self.failures += 1
            if self._q is None:
                raise
            return self._q
        self.iterations += iterations
        self._pelvis, self._com, self._q = pelvis, com, q
        return q

    def _with_pelvis_feedback(
        self, target: TaskSpaceTarget, base: tuple[float, ...] | None
    ) -> TaskSpaceTarget:
        """`target` with its COM moved by pelvis_gain x (planned - measured pelvis), in x, y."""
        if self.pelvis_gain <= 0.0 or base is None or self._pelvis is None:
            return target
        # The planned pelvis: the commanded one less what the last correction moved it.
        px = self._pelvis[0] - self._corr[0] / self.com_per_pelvis
        py = self._pelvis[1] - self._corr[1] / self.com_per_pelvis
        k = self.pelvis_gain
        self._corr = (k * (px - base[0]), k * (py - base[1]))
        c = target.com
        return TaskSpaceTarget(
            (c[0] + self._corr[0], c[1] + self._corr[1], c[2]),
            target.pelvis_yaw,
            target.left_sole,
            target.right_sole,
        )
