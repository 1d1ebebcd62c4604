"""The offline walker: milestones in, a robot backend stepped every dt, per-tick records out.

No Zenoh and no clocks (simulated time only): `railstep simulate`, the tests and the benchmarks
walk with it; the pattern-generator service runs the same pattern core from `node.py`. The
milestone source is asked for the next milestone at each step start, with the MEASURED feet;
what it returns becomes the step after the one in progress (by `StepAcceptance`, as in the
service). World frame throughout, m, rad and s.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from planar import Pose2, Stance
from robot_sim.backend import Observation, RobotBackend
from services.pattern_generator.acceptance import MIN_STEP, StepAcceptance
from services.pattern_generator.commander import (
    PELVIS_GAIN,
    TILT_GAIN,
    JointCommander,
    default_config,
)
from services.pattern_generator.footstep import Footstep, footstep_from_milestone
from services.pattern_generator.generator import PatternConfig, PatternGenerator
from services.simulation.records import (
    TickRecord,
    TouchdownRecord,
    WalkResult,
    measured_stance,
    touchdown_record,
)

__all__ = [
    "MilestoneSource",
    "StepRequest",
    "TickRecord",
    "TouchdownRecord",
    "WalkResult",
    "footstep_source",
    "measured_stance",
    "navigator_source",
    "walk",
]


@dataclass(frozen=True)
class StepRequest:
    """What the milestone source sees at a step start (world frame, m and rad).

    measured: the soles now. base: the feet after the step in progress (its support foot
    measured, its swing foot at its landing target); the milestone returned steps from it.
    """

    t: float  # s of simulated time
    step_index: int  # index the returned step will get
    measured: Stance
    base: Stance


MilestoneSource = Callable[[StepRequest], Any]  # -> navigator Milestone | Footstep | None


def footstep_source(footsteps: list[Footstep]) -> MilestoneSource:
    """A source that hands out a fixed footstep list, one per step start, then None."""
    it = iter(footsteps)

    def source(_: StepRequest) -> Footstep | None:
        """The next footstep of the list, None once it is used up."""
        return next(it, None)

    return source


def navigator_source(navigator: Any) -> MilestoneSource:
    """A source asking a navigator (`next_milestone(stance)`) for the step that follows the
    one in progress, from the measured support foot and the committed landing."""

    def source(req: StepRequest) -> Any:
        """The navigator's milestone from the request's base stance."""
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
    min_step: tuple[float, float] = MIN_STEP,
    inbox: Callable[[], Any] | None = None,
    on_tick: Callable[[TickRecord], None] | None = None,
    keep_records: bool = True,
    closed_loop: bool = True,
    pelvis_gain: float = PELVIS_GAIN,
    tilt_gain: float = TILT_GAIN,
) -> WalkResult:
    """Walk the milestones from `source` on `backend` until it has nothing more to give.

    start: reset the backend standing on these soles (None: walk from its current state).
    source: asked at each step start (and once per step period while standing) for the step
    after the one in progress; returns a navigator Milestone, a Footstep or None.
    inbox: polled every tick for milestones arriving asynchronously (e.g. over Zenoh); one that
    arrives replaces the next step not started (a standing milestone cancels it).
    Stops when the robot falls, after `max_time` s of simulated time, or once it has stood
    `idle_time` s with nothing more to walk. A milestone moving its swing foot less than
    `min_step` (m, rad) from where it is counts as standing (see StepAcceptance).
    keep_records False keeps only the last record (long-running services).
    closed_loop False never shows the generator a measurement (Kajita 2003's open loop; for
    comparison only -- the milestone source still sees the measured feet) and turns the
    pelvis and tilt feedback off. pelvis_gain, tilt_gain: see JointCommander.
    """
    cfg = config or default_config()
    walker = _Walker(
        backend,
        _start(backend, start),
        cfg,
        source,
        StepAcceptance(min_step),
        JointCommander(
            pelvis_gain=pelvis_gain if closed_loop else 0.0,
            tilt_gain=tilt_gain if closed_loop else 0.0,
        ),
        inbox=inbox,
        on_tick=on_tick,
        keep_records=keep_records,
        closed_loop=closed_loop,
    )
    n_idle = cfg.ticks(idle_time) if math.isfinite(idle_time) else None
    n_max = cfg.ticks(max_time) if math.isfinite(max_time) else None
    while n_max is None or walker.pg.tick_count < n_max:
        if not walker.tick() or walker.idle_for(n_idle):
            break
    return walker.finish()


def _start(backend: RobotBackend, start: Stance | None) -> Observation:
    """Reset `backend` standing on `start`'s soles, or just observe it (None)."""
    if start is None:
        return backend.observation()
    return backend.reset(
        Pose2(start.left.x, start.left.y, start.left.theta),
        Pose2(start.right.x, start.right.y, start.right.theta),
    )


class _Walker:
    """One walk in progress: the pattern, its commander, the milestones offered, the result."""

    def __init__(
        self,
        backend: RobotBackend,
        obs: Observation,
        cfg: PatternConfig,
        source: MilestoneSource,
        accept: StepAcceptance,
        command: JointCommander,
        *,
        inbox: Callable[[], Any] | None,
        on_tick: Callable[[TickRecord], None] | None,
        keep_records: bool,
        closed_loop: bool,
    ) -> None:
        self.backend, self.obs, self.cfg = backend, obs, cfg
        self.source, self.accept, self.command = source, accept, command
        self.inbox, self.on_tick = inbox, on_tick
        self.keep_records, self.closed_loop = keep_records, closed_loop
        self.pg = PatternGenerator(measured_stance(obs), cfg)
        self.result = WalkResult()
        self.exhausted = False  # the last milestone offered ends the plan in standing
        self.idle_ticks = 0
        self.check_at: dict[int, int] = {}  # tick -> index of the step whose landing to measure
        self.landed = 0

    def tick(self) -> bool:
        """One dt: plan, offer milestones, command, step the backend; False once fallen."""
        measured = measured_stance(self.obs)
        sample = self.pg.tick(measured if self.closed_loop else None)
        if sample.touchdown:  # steps land in the order they started
            self.check_at[sample.tick + self.cfg.n_ds] = self.landed
            self.landed += 1
        if sample.step_started and self.pg.active is not None:
            self.result.footsteps.append(self.pg.active.footstep)
        if sample.wants_milestone:
            pg = self.pg
            req = StepRequest(self.obs.t, pg.steps_started + len(pg.pending), measured,
                              pg.base_stance())  # fmt: skip
            self._offer(self.source(req))
        if self.inbox is not None and (raw := self.inbox()) is not None:
            self._offer(raw)
        q = self.command(sample, self.obs.base)
        self.obs = self.backend.step(q, self.cfg.dt)
        self._record(TickRecord(sample, q, self.obs))
        j = self.check_at.pop(sample.tick, None)
        if j is not None and j < len(self.result.footsteps):
            self.result.touchdowns.append(touchdown_record(j, self.obs, self.result.footsteps[j]))
        if self.obs.fallen:
            self.result.fallen = True
            return False
        self.idle_ticks = self.idle_ticks + 1 if (self.exhausted and self.pg.standing) else 0
        return True

    def idle_for(self, n_idle: int | None) -> bool:
        """Stood `n_idle` ticks with nothing more to walk and no landing left to measure."""
        return n_idle is not None and self.idle_ticks >= n_idle and not self.check_at

    def finish(self) -> WalkResult:
        """The result, with the counters of the commander and of step acceptance."""
        self.result.ik_failures = self.command.failures
        self.result.refused, self.result.deferred = self.accept.refused, self.accept.deferred
        return self.result

    def _offer(self, raw: Any) -> None:
        """A milestone (or None) as the next step; a refused one leaves the plan as it was."""
        accepted = self.accept.offer(self.pg, footstep_from_milestone(raw))
        self.exhausted = accepted.stands

    def _record(self, rec: TickRecord) -> None:
        """Keep `rec` (all of them, or only the last one) and hand it to `on_tick`."""
        records = self.result.records
        if self.keep_records or not records:
            records.append(rec)
        else:
            records[-1] = rec
        if self.on_tick is not None:
            self.on_tick(rec)
