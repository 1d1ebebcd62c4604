"""Online pattern generator: footsteps in, task-space targets out, one tick (dt) at a time.

A step lasts `step_time`: double support first (the ZMP moves from the previous support foot
to this step's support foot), then single support (the swing foot flies to its landing pose).
Footsteps arrive one at a time while walking; `submit` replaces the next step that has not
started, never the one in progress (`acceptance.judge` says when it may). With nothing queued
the robot finishes its step and stands (the ZMP, and so the COM, settles at the midpoint of the
feet).

Closed loop where Kajita 2003 is open loop: at each touchdown the plan is re-anchored to the
MEASURED support foot: the COM state is moved by the rigid transform that carries the planned
support sole onto the measured one, and both soles become the measured ones (the swing starts
from where the foot really is). Landing targets stay in the world, so errors do not accumulate
over a long walk.

No clocks: time is the tick counter; measurements come in as arguments to `tick`. World frame,
m and rad throughout. The joints are not this module's: see `commander.JointCommander`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from planar import Pose2, Stance, compose, mean_yaw
from planar import relative_pose as relative
from services.pattern_generator.acceptance import QueueView, Submission, judge
from services.pattern_generator.config import PatternConfig, PatternSample, Phase
from services.pattern_generator.footstep import Footstep, Side, stance_from_soles
from services.pattern_generator.pelvis import PelvisYaw
from services.pattern_generator.preview import PreviewAxes, PreviewGains, preview_gains
from services.pattern_generator.swing import SwingTrajectory, corrected_swing
from services.pattern_generator.zmp import ZmpReference, support_point

__all__ = ["PatternConfig", "PatternGenerator", "PatternSample", "stance_from_soles"]

Point = tuple[float, float]
PointMap = Callable[[np.ndarray], Point]  # a plan point (x, y) carried onto the measured feet


@dataclass
class _Step:
    """The step in progress: started at tick `start`, its ZMP leaving `zmp_from` (m)."""

    index: int
    footstep: Footstep
    start: int
    zmp_from: Point
    landing: Pose2
    swing: SwingTrajectory | None = None  # planned at liftoff

    @property
    def swing_side(self) -> Side:
        """The foot in the air."""
        return self.footstep.swing

    @property
    def support_side(self) -> Side:
        """The foot on the ground."""
        return self.footstep.support


@dataclass
class _TickEvents:
    """What happened in one tick (the flags of its PatternSample)."""

    started: bool = False
    liftoff: bool = False
    touchdown: bool = False
    correction: tuple[float, float, float] | None = None  # measured - planned support


class _Knots:
    """ZMP knots (tick, point in m) collected in order, then a ZmpReference."""

    def __init__(self) -> None:
        self.ts: list[float] = []
        self.ps: list[Point] = []

    def add(self, t: float, p: Point) -> None:
        """One knot: the ZMP at `p` at tick `t`."""
        self.ts.append(t)
        self.ps.append(p)

    def step(self, t: float, zmp_from: Point, support: Point, cfg: PatternConfig) -> None:
        """A step from tick `t`: the ZMP moves to the support foot in double support, stays."""
        self.ts += [t, t + cfg.n_ds, t + cfg.n_step]
        self.ps += [zmp_from, support, support]

    def reference(self) -> ZmpReference:
        """The piecewise-linear reference through the knots."""
        return ZmpReference(self.ts, self.ps)


def _identity(p: np.ndarray) -> Point:
    """A plan point left where it is."""
    return (float(p[0]), float(p[1]))


def _mid(feet: dict[str, Pose2]) -> Point:
    """Midpoint (m) of the two soles."""
    return (0.5 * (feet["left"].x + feet["right"].x), 0.5 * (feet["left"].y + feet["right"].y))


class PatternGenerator:
    """Kajita 2003 preview-control walking pattern, online and re-anchored at each step.

    stance: the soles to start from (world). com_xy: the COM to start from (m, world; default
    the feet midpoint).
    """

    def __init__(
        self,
        stance: Stance,
        config: PatternConfig | None = None,
        com_xy: Point | None = None,
    ) -> None:
        self.config = cfg = config or PatternConfig()
        self.gains: PreviewGains = preview_gains(
            cfg.dt, cfg.com_height, cfg.preview_time, cfg.qe, cfg.r
        )
        self.tick_count = 0
        self.feet: dict[str, Pose2] = {"left": Pose2(*stance.left), "right": Pose2(*stance.right)}
        mid = _mid(self.feet)
        self.preview = PreviewAxes(self.gains, com_xy if com_xy is not None else mid)
        self.active: _Step | None = None
        self.pending: list[Footstep] = []
        self.next_start: int | None = None
        self._defer_until: int | None = None  # a deferred next step starts no earlier
        self._pelvis = PelvisYaw(
            mean_yaw(self.feet["left"].theta, self.feet["right"].theta),
            cfg.n_ds,
            cfg.pelvis_turn_in_double_support,
        )
        self.steps_started = 0
        self._stand_knots: tuple[list[float], list[Point]] = ([0.0], [mid])
        self._ref = self._rebuild()

    # -- plan -------------------------------------------------------------------------------

    @property
    def standing(self) -> bool:
        """No step in progress and none queued."""
        return self.active is None and not self.pending

    def submit(self, footstep: Footstep | None) -> Submission:
        """Make `footstep` the next step that has not started (later queued steps, planned on
        the old one, are dropped); None cancels the queued steps: stop after this step.

        Whether it may, and when, is `acceptance.judge`'s: "taken", "refused" (the queued step
        stays) or "deferred" (the robot stops, stands `start_delay` s, then takes it).
        """
        outcome = judge(self._queue_view(), None if footstep is None else footstep.support)
        if outcome == "refused":
            return outcome
        if outcome == "deferred":
            if self._defer_until is None:
                assert self.active is not None  # judge defers only during a step
                self._defer_until = self.active.start + self.config.n_step + self._n_start()
        elif footstep is None:
            self._defer_until = None
        self.pending = [] if footstep is None else [footstep]
        self._queue_changed()
        return outcome

    def extend(self, footsteps: Iterable[Footstep]) -> None:
        """Queue several steps after those already queued (a preview over a known plan)."""
        self.pending.extend(footsteps)
        self._queue_changed()

    def base_stance(self) -> Stance:
        """Feet after the step in progress (its landing target): what the next step follows."""
        feet = dict(self.feet)
        if self.active is not None:
            feet[self.active.swing_side] = self.active.landing
        return Stance(feet["left"], feet["right"])

    def _queue_view(self) -> QueueView:
        """The plan now, as `judge` sees it."""
        lock = self.config.ticks(self.config.lock_time)
        queued = self.pending[0].support if self.pending else None
        a = self.active
        if a is None:
            late = self.next_start is not None and self.next_start - self.tick_count <= lock
            return QueueView(stepping=False, late=late, queued=queued)
        late = a.start + self.config.n_step - self.tick_count <= lock
        return QueueView(
            True, late, queued, deferred=self._defer_until is not None, active=a.support_side
        )

    def _n_start(self) -> int:
        """Ticks of standing before a step from rest: the start delay, at least the settling."""
        cfg = self.config
        return max(cfg.ticks(cfg.start_delay), cfg.ticks(cfg.settle_time))

    def _queue_changed(self) -> None:
        """Schedule the first step from standing, and rebuild the ZMP reference."""
        if self.active is None:
            if self.pending and self.next_start is None:
                # Not before the standing ZMP has settled: the plan starts from a rest state.
                settled = int(self._stand_knots[0][-1])
                delay = self.config.ticks(self.config.start_delay)
                self.next_start = max(self.tick_count + delay, settled)
            if not self.pending:
                self.next_start = None
        self._ref = self._rebuild()

    def _resolve_landing(self, fs: Footstep, feet: dict[str, Pose2]) -> Pose2:
        """Where `fs` lands (world): its landing, or (`landing="relative"`) the same pose
        relative to where its support foot is in `feet`."""
        if self.config.landing == "relative":
            local = relative(fs.landing, fs.foot(fs.support))
            return compose(feet[fs.support], local)
        return Pose2(*fs.landing)

    def _support_point(self, feet: dict[str, Pose2], side: str) -> Point:
        """ZMP target (m, world) on the `side` sole of `feet`."""
        return support_point(feet[side], side, self.config.zmp_offset)

    def _rebuild(self) -> ZmpReference:
        """ZMP knots of the step in progress, the queued steps and the standing after them."""
        cfg = self.config
        knots = _Knots()
        feet = dict(self.feet)
        if self.active is not None:
            t, prev = self._active_knots(knots, feet)
        else:
            t, prev = self._standing_knots(knots)
        for fs in self.pending:
            sup = self._support_point(feet, fs.support)
            knots.step(t, prev, sup, cfg)
            feet[fs.swing] = self._resolve_landing(fs, feet)
            t, prev = t + cfg.n_step, sup
        if self.active is not None or self.pending:
            knots.add(t, prev)
            knots.add(t + cfg.ticks(cfg.settle_time), _mid(feet))
        return knots.reference()

    def _active_knots(self, knots: _Knots, feet: dict[str, Pose2]) -> tuple[float, Point]:
        """Knots of the step in progress (and of a deferred stop after it); lands its swing
        foot in `feet`. Returns where the next step starts: tick and ZMP point."""
        cfg = self.config
        a = self.active
        assert a is not None
        sup = self._support_point(feet, a.support_side)
        knots.step(a.start, a.zmp_from, sup, cfg)
        feet[a.swing_side] = a.landing
        t, prev = a.start + cfg.n_step, sup
        if self._defer_until is not None and self.pending:  # stand first, then step
            mid = _mid(feet)
            settled = t + cfg.ticks(cfg.settle_time)
            knots.add(t, prev)
            knots.add(settled, mid)
            t, prev = max(self._defer_until, int(settled)), mid
        return t, prev

    def _standing_knots(self, knots: _Knots) -> tuple[float, Point]:
        """Knots of the standing ZMP; returns where the first queued step starts."""
        for t_knot, p_knot in zip(*self._stand_knots, strict=True):
            knots.add(t_knot, p_knot)
        t = self.next_start if self.next_start is not None else self.tick_count
        stand = ZmpReference(knots.ts, knots.ps).at(t)
        prev = (float(stand[0]), float(stand[1]))
        if self.pending:
            knots.add(t, prev)
        return t, prev

    # -- run --------------------------------------------------------------------------------

    def tick(self, measured: Stance | Any | None = None) -> PatternSample:
        """Advance one dt. `measured`: the measured soles (world) -- a Stance, or anything with
        `left_sole`/`right_sole` (x, y, z, yaw) such as a backend Observation -- used at
        touchdown (and at the first step from standing) to re-anchor and during single support
        for the swing feedback; None runs open loop.

        Returns the targets for the end of the tick.
        """
        if measured is not None and not isinstance(measured, Stance):
            measured = stance_from_soles(measured.left_sole, measured.right_sole)
        cfg = self.config
        k = self.tick_count
        ev = _TickEvents()
        old_ref = self._ref
        moved: PointMap = _identity
        a = self.active
        if a is not None and k == a.start + cfg.n_step:
            moved = self._touchdown(k, a, measured, ev)
        due = self.next_start is not None and k >= self.next_start
        if self.active is None and self.pending and due:
            self._start_step(k, measured, old_ref, moved, ev)
        a = self.active
        if a is not None and k == a.start + cfg.n_ds:
            self._liftoff(a)
            ev.liftoff = True
        if ev.started or ev.liftoff or ev.touchdown:
            self._ref = self._rebuild()
        ref_x, ref_y, preview_x, preview_y = self._ref.preview_terms(k, self.gains.gd)
        self.preview.step_previewed(ref_x, ref_y, preview_x, preview_y)
        self.tick_count = k + 1
        return self._sample(k, (ref_x, ref_y), ev, measured)

    def _touchdown(self, k: int, a: _Step, measured: Stance | None, ev: _TickEvents) -> PointMap:
        """Step `a` lands at tick `k`: re-anchor on the measured feet, then stand or go on.
        Returns the map carrying plan points onto the measured feet."""
        cfg = self.config
        self.feet[a.swing_side] = a.landing
        self.active = None
        ev.touchdown = True
        self._pelvis.touchdown(k)
        moved: PointMap = _identity
        if measured is not None:
            # Anchor on the foot that carried the robot through the swing: the COM was
            # realised relative to it, so the moved COM is where the robot's really is.
            ev.correction, moved = self._reanchor(a.support_side, measured)
        defer, self._defer_until = self._defer_until, None
        if not self.pending or (defer is not None and defer > k):
            sup = self._support_point(self.feet, a.support_side)
            settle = k + cfg.ticks(cfg.settle_time)
            self._stand_knots = ([k, settle], [sup, _mid(self.feet)])
            self.next_start = defer if self.pending else None
        else:
            self.next_start = k
        return moved

    def _start_step(
        self,
        k: int,
        measured: Stance | None,
        old_ref: ZmpReference,
        moved: PointMap,
        ev: _TickEvents,
    ) -> None:
        """The first queued step starts at tick `k`, its ZMP leaving where the old plan had it
        (carried onto the measured feet)."""
        fs = self.pending.pop(0)
        if measured is not None and not ev.touchdown:  # first step from standing
            ev.correction, moved = self._reanchor(fs.support, measured)
        self.active = _Step(
            self.steps_started,
            fs,
            k,
            moved(old_ref.at(k)),
            self._resolve_landing(fs, self.feet),
        )
        self.steps_started += 1
        self.next_start = None
        ev.started = True

    def _liftoff(self, a: _Step) -> None:
        """End of double support: fix the landing and plan the swing."""
        cfg = self.config
        a.landing = self._resolve_landing(a.footstep, self.feet)
        a.swing = SwingTrajectory(
            self.feet[a.swing_side],
            a.landing,
            cfg.n_ss * cfg.dt,
            cfg.step_height,
            cfg.ground_z,
        )

    def _reanchor(
        self, anchor: str, measured: Stance
    ) -> tuple[tuple[float, float, float], PointMap]:
        """Carry the plan onto the measured `anchor` sole: the COM state moves by the rigid 2-D
        transform taking the planned anchor sole onto the measured one, so the COM seen from
        the support foot -- what the joints realise -- does not jump, nor does the pelvis yaw
        (turned by the same angle); both soles become the measured ones. Returns the
        correction (dx, dy, dyaw) and the point transform."""
        planned = self.feet[anchor]
        m = Pose2(*measured.foot(anchor))
        rel = relative(m, planned)
        self.preview.transform(rel.theta, (planned.x, planned.y), (m.x, m.y))
        self._pelvis.turn(rel.theta)
        self.feet = {"left": Pose2(*measured.left), "right": Pose2(*measured.right)}
        c, s = math.cos(rel.theta), math.sin(rel.theta)

        def moved(p: np.ndarray) -> Point:
            """`p` (m, world) carried by the transform."""
            dx, dy = float(p[0]) - planned.x, float(p[1]) - planned.y
            return (m.x + c * dx - s * dy, m.y + s * dx + c * dy)

        return (m.x - planned.x, m.y - planned.y, rel.theta), moved

    def _swing_sole(
        self, a: _Step, t: float, measured: Stance | None
    ) -> tuple[float, float, float, float]:
        """Swing sole command (x, y, z, yaw) at t s after liftoff: corrected for the measured
        support-foot slip with `swing_feedback` (see swing.corrected_swing)."""
        assert a.swing is not None
        if measured is None or not self.config.swing_feedback:
            return a.swing.sample(t)
        side = a.support_side
        return corrected_swing(
            a.swing, t, self.feet[side], measured.foot(side), self.config.swing_feedback_limit
        )

    def _sample(
        self, k: int, ref_now: Point, ev: _TickEvents, measured: Stance | None
    ) -> PatternSample:
        """The targets at the end of tick `k`."""
        cfg = self.config
        gz = cfg.ground_z
        lf, rf = self.feet["left"], self.feet["right"]
        left, right = (lf.x, lf.y, gz, lf.theta), (rf.x, rf.y, gz, rf.theta)
        a = self.active
        phase: Phase = "stand"
        if a is not None:
            phase = "double"
            if a.swing is not None and k >= a.start + cfg.n_ds:
                phase = "single"
                t_sw = (k + 1 - a.start - cfg.n_ds) * cfg.dt
                swing = self._swing_sole(a, t_sw, measured)
                if a.swing_side == "left":
                    left = swing
                else:
                    right = swing
        cx, cy, vx, vy = self.preview.com_xy()
        return PatternSample(
            tick=k,
            t=(k + 1) * cfg.dt,
            phase=phase,
            support=a.support_side if a is not None else None,
            step_index=a.index if a is not None else self.steps_started - 1,
            com=(cx, cy, gz + cfg.com_height),
            com_vel=(vx, vy),
            zmp_ref=ref_now,
            zmp=self.preview.zmp_xy(),
            pelvis_yaw=self._pelvis(k, left[3], right[3], phase == "single"),
            left_sole=left,
            right_sole=right,
            step_started=ev.started,
            liftoff=ev.liftoff,
            touchdown=ev.touchdown,
            wants_milestone=ev.started or (self.standing and k % cfg.n_step == 0),
            anchor_correction=ev.correction,
        )
