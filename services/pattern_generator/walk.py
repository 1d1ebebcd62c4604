"""The walking loop: milestones in, a robot backend stepped every dt, per-tick records out.

No Zenoh and no clocks (simulated time only): `railstep simulate` and the pattern-generator
service both drive this loop. The milestone source is asked for the next milestone at each step
start, with the MEASURED feet; what it returns becomes the step after the one in progress.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planar import Pose2, Stance, wrap_angle
from planar import relative_pose as relative
from robot_sim.backend import Observation, RobotBackend
from robot_sim.kinematics import (
    NOMINAL_COM_HEIGHT,
    TaskSpaceTarget,
    UnreachableError,
    solve_whole_body,
)
from services.pattern_generator.footstep import Footstep, footstep_from_milestone, other_side
from services.pattern_generator.generator import (
    PatternConfig,
    PatternGenerator,
    PatternSample,
    stance_from_soles,
)

#: COM-target correction per metre of pelvis tracking error (see JointCommander): 0.5 kept a
#: PyBullet robot steered by random targets up where 0 let one in six fall within 40 s.
PELVIS_GAIN = 0.5


def default_config(**overrides: Any) -> PatternConfig:
    """PatternConfig for the railstep humanoid (its nominal COM height), with overrides."""
    return PatternConfig(**{"com_height": NOMINAL_COM_HEIGHT, **overrides})


def measured_stance(obs: Observation) -> Stance:
    """The observation's soles as a Stance of Pose2 (x, y, yaw; world)."""
    return stance_from_soles(obs.left_sole, obs.right_sole)


def task_space_target(sample: PatternSample) -> TaskSpaceTarget:
    """The robot's IK target for one pattern sample."""
    return TaskSpaceTarget(sample.com, sample.pelvis_yaw, sample.left_sole, sample.right_sole)


class JointCommander:
    """Pattern sample -> 12 joint targets by the robot's whole-body IK.

    Warm start: the pelvis guess is the last pelvis moved by the COM change divided by the
    COM-per-pelvis ratio (~0.8), so most ticks converge on the first evaluation. tol (m) is the
    COM error accepted: 0.1 mm is far below what 5 ms position servos track.
    An unreachable or non-converging target keeps the previous command (counted in `failures`).
    """

    def __init__(
        self, tol: float = 1e-4, com_per_pelvis: float = 0.8, pelvis_gain: float = 0.0
    ) -> None:
        self.tol = tol
        self.com_per_pelvis = com_per_pelvis
        self.pelvis_gain = pelvis_gain
        self._pelvis: np.ndarray | None = None
        self._com: np.ndarray | None = None
        self._q: np.ndarray | None = None
        self._corr = (0.0, 0.0)  # COM correction of the last command (m)
        self.failures = 0
        self.iterations = 0

    def __call__(self, sample: PatternSample, base: tuple[float, ...] | None = None) -> np.ndarray:
        """Joint targets (rad) for `sample`. base: the measured pelvis (x, y, z, roll, pitch,
        yaw); with `pelvis_gain` > 0 the COM target moves by gain x (commanded - measured
        pelvis, horizontally) so the servos' lag and a body tipping over are pushed back."""
        target = task_space_target(sample)
        if self.pelvis_gain > 0.0 and base is not None and self._pelvis is not None:
            # The planned pelvis: the commanded one less what the last correction moved it.
            px = self._pelvis[0] - self._corr[0] / self.com_per_pelvis
            py = self._pelvis[1] - self._corr[1] / self.com_per_pelvis
            k = self.pelvis_gain
            self._corr = (k * (px - base[0]), k * (py - base[1]))
            c = target.com
            target = TaskSpaceTarget(
                (c[0] + self._corr[0], c[1] + self._corr[1], c[2]), target.pelvis_yaw,
                target.left_sole, target.right_sole,
            )  # fmt: skip
        guess = None
        if self._pelvis is not None and self._com is not None:
            guess = self._pelvis + (np.asarray(target.com) - self._com) / self.com_per_pelvis
        try:
            sol = solve_whole_body(target, pelvis_guess=guess, tol=self.tol)
        except (UnreachableError, ValueError):
            self.failures += 1
            if self._q is None:
                raise
            return self._q
        self.iterations += sol.iterations
        self._pelvis, self._com, self._q = sol.pelvis_pos, sol.com, sol.q
        return sol.q


@dataclass(frozen=True)
class StepRequest:
    """What the milestone source sees at a step start (world frame, m and rad).

    measured: the soles now. base: the feet after the step in progress (its support foot
    measured, its swing foot at its landing target); the milestone returned steps from it.
    """

    t: float
    step_index: int  # index the returned step will get
    measured: Stance
    base: Stance


MilestoneSource = Callable[[StepRequest], Any]  # -> navigator Milestone | Footstep | None


@dataclass(frozen=True)
class TickRecord:
    """One tick: the plan sample, the command sent and what was measured after it."""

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
        return math.hypot(self.error[0], self.error[1])


@dataclass
class WalkResult:
    records: list[TickRecord] = field(default_factory=list)
    touchdowns: list[TouchdownRecord] = field(default_factory=list)
    footsteps: list[Footstep] = field(default_factory=list)
    fallen: bool = False
    ik_failures: int = 0
    deferred: int = 0  # milestones taken after a stop (they came too late to follow directly)
    refused: int = 0  # milestones too late to change the next step (it stayed as planned)

    @property
    def final(self) -> Observation:
        return self.records[-1].obs

    @property
    def sim_time(self) -> float:
        return self.records[-1].obs.t if self.records else 0.0


def footstep_source(footsteps: list[Footstep]) -> MilestoneSource:
    """A source that hands out a fixed footstep list, one per step start, then None."""
    it = iter(footsteps)

    def source(_: StepRequest) -> Footstep | None:
        return next(it, None)

    return source


def navigator_source(navigator: Any) -> MilestoneSource:
    """A source asking a navigator (`next_milestone(stance)`) for the step that follows the
    one in progress, from the measured support foot and the committed landing."""

    def source(req: StepRequest) -> Any:
        return navigator.next_milestone(req.base)

    return source


def walk(
    backend: RobotBackend,
    source: MilestoneSource,
    *,
    start: Stance | None = None,
    config: PatternConfig | None = None,
    max_time: float = 120.0,
    idle_time: float = 1.0,
    min_step: tuple[float, float] = (0.003, math.radians(1.0)),
    inbox: Callable[[], Any] | None = None,
    on_tick: Callable[[TickRecord], None] | None = None,
    keep_records: bool = True,
    closed_loop: bool = True,
    pelvis_gain: float = PELVIS_GAIN,
) -> WalkResult:
    """Walk the milestones from `source` on `backend` until it has nothing more to give.

    start: reset the backend standing on these soles (None: walk from its current state).
    source: asked at each step start (and once per step period while standing) for the step
    after the one in progress; returns a navigator Milestone, a Footstep or None.
    inbox: polled every tick for milestones arriving asynchronously (e.g. over Zenoh); one that
    arrives replaces the next step not started (a standing milestone cancels it).
    Stops when the robot falls, after `max_time` s of simulated time, or once it has stood
    `idle_time` s with nothing more to walk. A milestone moving its swing foot less than
    `min_step` (m, rad) from where it is counts as standing: with measured feet a navigator
    never sees its goal stance exactly and would otherwise mark time in millimetre steps.
    keep_records False keeps only the last record (long-running services).
    closed_loop False never shows the generator a measurement (Kajita 2003's open loop; for
    comparison only -- the milestone source still sees the measured feet) and turns the
    pelvis feedback off. pelvis_gain: see JointCommander.
    """
    cfg = config or default_config()
    if start is not None:
        obs = backend.reset(
            Pose2(start.left.x, start.left.y, start.left.theta),
            Pose2(start.right.x, start.right.y, start.right.theta),
        )
    else:
        obs = backend.observation()
    pg = PatternGenerator(measured_stance(obs), cfg)
    command = JointCommander(pelvis_gain=pelvis_gain if closed_loop else 0.0)
    result = WalkResult()
    n_idle = cfg.ticks(idle_time) if math.isfinite(idle_time) else None
    idle_ticks = 0
    exhausted = False
    check_at: dict[int, int] = {}  # tick -> index of the step whose landing to measure
    landed = 0
    n_max = cfg.ticks(max_time) if math.isfinite(max_time) else None

    def offer(raw: Any, base: Stance) -> bool:
        """Submit a milestone as the next step; whether the plan now ends in standing."""
        fs = footstep_from_milestone(raw)
        negligible = fs is not None and negligible_step(fs, base, min_step)
        outcome = pg.submit(None if negligible else fs)
        if outcome == "refused" and negligible:  # too late to stop: step in place instead
            outcome, negligible = pg.submit(fs), False
        if outcome == "refused":  # too late to change the next step: it stays as planned
            result.refused += 1
            return False
        if outcome == "deferred":
            result.deferred += 1
        return fs is None or negligible

    while n_max is None or pg.tick_count < n_max:
        measured = measured_stance(obs)
        sample = pg.tick(measured if closed_loop else None)
        if sample.touchdown:  # steps land in the order they started
            check_at[sample.tick + cfg.n_ds] = landed
            landed += 1
        if sample.step_started and pg.active is not None:
            result.footsteps.append(pg.active.footstep)
        if sample.wants_milestone:
            req = StepRequest(obs.t, pg.steps_started + len(pg.pending), measured,
                              pg.base_stance())  # fmt: skip
            exhausted = offer(source(req), req.base)
        if inbox is not None and (raw := inbox()) is not None:
            exhausted = offer(raw, pg.base_stance())
        q = command(sample, obs.base)
        obs = backend.step(q, cfg.dt)
        rec = TickRecord(sample, q, obs)
        if keep_records or not result.records:
            result.records.append(rec)
        else:
            result.records[-1] = rec
        if on_tick is not None:
            on_tick(rec)
        j = check_at.pop(sample.tick, None)
        if j is not None and j < len(result.footsteps):
            result.touchdowns.append(_touchdown(j, obs, result.footsteps[j]))
        if obs.fallen:
            result.fallen = True
            break
        idle_ticks = idle_ticks + 1 if (exhausted and pg.standing) else 0
        if n_idle is not None and idle_ticks >= n_idle and not check_at:
            break
    result.ik_failures = command.failures
    return result


def negligible_step(fs: Footstep, base: Stance, min_step: tuple[float, float]) -> bool:
    """`fs` moves its foot less than `min_step` (m, rad) from where `base` has it."""
    d = relative(fs.landing, base.foot(fs.swing))
    return math.hypot(d.x, d.y) < min_step[0] and abs(d.theta) < min_step[1]


def _touchdown(index: int, obs: Observation, fs: Footstep) -> TouchdownRecord:
    m = measured_stance(obs)
    sup = other_side(fs.swing)
    meas = relative(m.foot(fs.swing), m.foot(sup))
    plan = relative(fs.landing, fs.foot(sup))
    err = (meas.x - plan.x, meas.y - plan.y, wrap_angle(meas.theta - plan.theta))
    return TouchdownRecord(index, obs.t, fs, m, err)
