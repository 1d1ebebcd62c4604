"""Joint commander: a pattern sample (task space, world frame) -> 12 joint targets (rad).

The pattern generator's tick core (`generator.py`) knows nothing of the robot; this module is
where the railstep humanoid comes in: its whole-body IK (`robot_sim.kinematics`) and its
nominal COM height.
"""

from __future__ import annotations

import contextlib
from typing import Any

import numpy as np

from robot_sim import leg_chain as lc
from robot_sim import model
from robot_sim.kinematics import (
    NOMINAL_COM_HEIGHT,
    TaskSpaceTarget,
    UnreachableError,
    leg_angles_floats,
    solve_whole_body_floats,
)
from services.pattern_generator.config import PatternConfig, PatternSample

#: COM-target correction per metre of pelvis tracking error (see JointCommander): 0.5 kept a
#: PyBullet robot steered by random targets up where 0 let one in six fall within 40 s.
PELVIS_GAIN = 0.5
#: Stance-leg counter-roll per radian of measured pelvis roll (see JointCommander). The soak's
#: random targets in one process, three physics steps of 1/600 s, 600 s (seed 11): the pelvis
#: tilt's 99.9th percentile 0.0252 rad at 0, 0.0090 at 2 (five steps of 1 ms: 0.0072 at 0,
#: 0.0031 at 2).
#: Pitch too (gain 2) made it 0.0054, but a walk frozen 12 ticks then fell where it had not
#: (`python -m bench.bench_tilt`, `python -m bench.bench_command_freeze`).
TILT_GAIN = 2.0
#: Share of a new roll measurement in the filtered roll the feedback uses, per 5 ms tick: on a
#: robot whose body follows its joints exactly (the kinematic backend) the counter-roll comes
#: back as measured roll one tick later, a loop of gain TILT_GAIN that the filter keeps
#: stable (|1 - TILT_FILTER (1 + TILT_GAIN)| < 1).
TILT_FILTER = 0.3
#: A filtered roll smaller than this (rad) is not fed back: the legs would move < 1e-9 rad.
MIN_ROLL = 5e-10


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

    Roll feedback (tilt_gain > 0): each leg on the ground (the support leg, both in double
    support and standing) is solved for a pelvis rolled back by tilt_gain x the measured
    roll (filtered, TILT_FILTER), so its servos push a body tipping sideways upright harder
    than their own stiffness would: it tips about a sole's edge, where the servos see no
    error to correct. The swing leg is left as planned (solving it on the measured tilt, to
    land flat, did not reduce the tilt).
    """

    def __init__(
        self,
        tol: float = 1e-4,
        com_per_pelvis: float = 0.8,
        pelvis_gain: float = 0.0,
        tilt_gain: float = 0.0,
        tilt_filter: float = TILT_FILTER,
    ) -> None:
        self.tol = tol
        self.com_per_pelvis = com_per_pelvis
        self.pelvis_gain = pelvis_gain
        self.tilt_gain = tilt_gain
        self.tilt_filter = tilt_filter
        self._roll = 0.0  # the measured pelvis roll, filtered (rad)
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
        self._pelvis, self._com = pelvis, com
        if self.tilt_gain > 0.0 and base is not None:
            self._roll += self.tilt_filter * (base[3] - self._roll)
            if abs(self._roll) > MIN_ROLL:
                q = self._counter_rolled(q, pelvis, sample, self._roll)
        self._q = q
        return q

    def _counter_rolled(
        self,
        q: tuple[float, ...],
        pelvis: tuple[float, float, float],
        sample: PatternSample,
        roll: float,
    ) -> tuple[float, ...]:
        """`q` with each leg on the ground solved for the pelvis at `pelvis` (m, world) rolled
        by -tilt_gain x `roll` (rad, about the pelvis's x axis: R = Rz(yaw) Rx(roll))."""
        rot = lc.rot_axis(lc.rz(sample.pelvis_yaw), "x", -self.tilt_gain * roll)
        legs = [q[:6], q[6:]]
        for i, (side, sole) in enumerate(
            zip(model.SIDES, (sample.left_sole, sample.right_sole), strict=True)
        ):
            if sample.phase == "single" and sample.support != side:
                continue  # the swing leg
            with contextlib.suppress(UnreachableError):  # else that leg stays as planned
                legs[i] = leg_angles_floats(pelvis, rot, sole, side)
        return legs[0] + legs[1]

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
