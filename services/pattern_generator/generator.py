"""Online pattern generator: footsteps in, task-space targets out, one tick (dt) at a time.

A step lasts `step_time`: double support first (the ZMP moves from the previous support foot
to this step's support foot), then single support (the swing foot flies to its landing pose).
Footsteps arrive one at a time while walking; `submit` replaces the next step that has not
started, never the one in progress. With nothing queued the robot finishes its step and stands
(the ZMP, and so the COM, settles at the midpoint of the feet).

Closed loop where Kajita 2003 is open loop: at each touchdown the plan is re-anchored to the
MEASURED support foot: the COM state is moved by the rigid transform that carries the planned
support sole onto the measured one, and both soles become the measured ones (the swing starts
from where the foot really is). Landing targets stay in the world, so errors do not accumulate
over a long walk.

No clocks: time is the tick counter; measurements come in as arguments to `tick`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any, Literal

import numpy as np

from planar import Pose2, Stance, compose, mean_yaw, wrap_angle
from planar import relative_pose as relative
from schemas.rates import JOINT_COMMAND_PERIOD_S, STEP_PERIOD_S
from services.pattern_generator.acceptance import QueueView, Submission, judge
from services.pattern_generator.footstep import Footstep, Side
from services.pattern_generator.preview import PreviewAxes, PreviewGains, preview_gains
from services.pattern_generator.swing import SwingTrajectory, quintic
from services.pattern_generator.zmp import ZmpReference, support_point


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
    pelvis_turn_in_double_support: bool = True  # see PatternGenerator._pelvis_yaw
    lock_time: float = 0.45  # the ZMP path into the next step is fixed this long before it
    qe: float = 1.0
    r: float = 1e-6
    ground_z: float = 0.0

    def ticks(self, seconds: float) -> int:
        return max(1, int(round(seconds / self.dt)))

    @cached_property  # frozen dataclass: computed once per config
    def n_step(self) -> int:
        return self.ticks(self.step_time)

    @cached_property  # frozen dataclass: computed once per config
    def n_ds(self) -> int:
        return min(self.n_step - 1, self.ticks(self.step_time * self.double_support_ratio))

    @cached_property  # frozen dataclass: computed once per config
    def n_ss(self) -> int:
        return self.n_step - self.n_ds


Phase = Literal["stand", "double", "single"]


@dataclass(frozen=True)
class PatternSample:
    """Targets for the end of this tick, t = (tick + 1) * dt; world frame, m and rad."""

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


@dataclass
class _Step:
    index: int
    footstep: Footstep
    start: int
    zmp_from: tuple[float, float]
    landing: Pose2
    swing: SwingTrajectory | None = None

    @property
    def swing_side(self) -> Side:
        return self.footstep.swing

    @property
    def support_side(self) -> Side:
        return self.footstep.support


def stance_from_soles(left: Sequence[float], right: Sequence[float]) -> Stance:
    """Stance from two sole poses (x, y, z, yaw), e.g. an Observation's; yaw wrapped."""
    return Stance(
        Pose2(float(left[0]), float(left[1]), wrap_angle(float(left[3]))),
        Pose2(float(right[0]), float(right[1]), wrap_angle(float(right[3]))),
    )


def _identity(p: np.ndarray) -> tuple[float, float]:
    return (float(p[0]), float(p[1]))


class PatternGenerator:
    """Kajita 2003 preview-control walking pattern, online and re-anchored at each step."""

    def __init__(
        self,
        stance: Stance,
        config: PatternConfig | None = None,
        com_xy: tuple[float, float] | None = None,
    ) -> None:
        self.config = cfg = config or PatternConfig()
        self.gains: PreviewGains = preview_gains(
            cfg.dt, cfg.com_height, cfg.preview_time, cfg.qe, cfg.r
        )
        self.tick_count = 0
        self.feet: dict[str, Pose2] = {"left": Pose2(*stance.left), "right": Pose2(*stance.right)}
        mid = self._mid(self.feet)
        self.preview = PreviewAxes(self.gains, com_xy if com_xy is not None else mid)
        self.active: _Step | None = None
        self.pending: list[Footstep] = []
        self.next_start: int | None = None
        self._defer_until: int | None = None  # a deferred next step starts no earlier
        self._last_pelvis_yaw = mean_yaw(self.feet["left"].theta, self.feet["right"].theta)
        self._yaw_from: float | None = None  # pelvis yaw at the last touchdown
        self._yaw_from_tick = 0
        self.steps_started = 0
        self._stand_knots: tuple[list[float], list[tuple[float, float]]] = ([0.0], [mid])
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

    def _queue_view(self) -> QueueView:
        """The plan now, as `judge` sees it."""
        lock = self.config.ticks(self.config.lock_time)
        queued = self.pending[0].support if self.pending else None
        a = self.active
        if a is None:
            late = self.next_start is not None and self.next_start - self.tick_count <= lock
            return QueueView(stepping=False, late=late, queued=queued)
        late = a.start + self.config.n_step - self.tick_count <= lock
        return QueueView(True, late, queued, deferred=self._defer_until is not None)

    def _n_start(self) -> int:
        cfg = self.config
        return max(cfg.ticks(cfg.start_delay), cfg.ticks(cfg.settle_time))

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

    def _queue_changed(self) -> None:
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
        if self.config.landing == "relative":
            local = relative(fs.landing, fs.foot(fs.support))
            return compose(feet[fs.support], local)
        return Pose2(*fs.landing)

    @staticmethod
    def _mid(feet: dict[str, Pose2]) -> tuple[float, float]:
        return (0.5 * (feet["left"].x + feet["right"].x), 0.5 * (feet["left"].y + feet["right"].y))

    def _support_point(self, feet: dict[str, Pose2], side: str) -> tuple[float, float]:
        return support_point(feet[side], side, self.config.zmp_offset)

    def _rebuild(self) -> ZmpReference:
        """ZMP knots of the step in progress, the queued steps and the standing after them."""
        cfg = self.config
        ts: list[float] = []
        ps: list[tuple[float, float]] = []
        feet = dict(self.feet)
        if self.active is not None:
            a = self.active
            sup = self._support_point(feet, a.support_side)
            ts += [a.start, a.start + cfg.n_ds, a.start + cfg.n_step]
            ps += [a.zmp_from, sup, sup]
            feet[a.swing_side] = a.landing
            t, prev = a.start + cfg.n_step, sup
            if self._defer_until is not None and self.pending:  # stand first, then step
                mid = self._mid(feet)
                ts += [t, t + cfg.ticks(cfg.settle_time)]
                ps += [prev, mid]
                t, prev = max(self._defer_until, int(ts[-1])), mid
        else:
            ts += list(self._stand_knots[0])
            ps += list(self._stand_knots[1])
            t = self.next_start if self.next_start is not None else self.tick_count
            stand = ZmpReference(ts, ps).at(t)
            prev = (float(stand[0]), float(stand[1]))
            if self.pending:
                ts.append(t)
                ps.append(prev)
        for fs in self.pending:
            sup = self._support_point(feet, fs.support)
            ts += [t, t + cfg.n_ds, t + cfg.n_step]
            ps += [prev, sup, sup]
            feet[fs.swing] = self._resolve_landing(fs, feet)
            t, prev = t + cfg.n_step, sup
        if self.active is not None or self.pending:
            ts += [t, t + cfg.ticks(cfg.settle_time)]
            ps += [prev, self._mid(feet)]
        return ZmpReference(ts, ps)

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
        started = liftoff = touchdown = False
        correction: tuple[float, float, float] | None = None
        dirty = False

        old_ref = self._ref
        moved = _identity
        a = self.active
        if a is not None and k == a.start + cfg.n_step:  # touchdown
            self.feet[a.swing_side] = a.landing
            self.active = None
            touchdown = dirty = True
            self._yaw_from, self._yaw_from_tick = self._last_pelvis_yaw, k
            if measured is not None:
                # Anchor on the foot that carried the robot through the swing: the COM was
                # realised relative to it, so the moved COM is where the robot's really is.
                correction, moved = self._reanchor(a.support_side, measured)
            defer, self._defer_until = self._defer_until, None
            if not self.pending or (defer is not None and defer > k):
                sup = self._support_point(self.feet, a.support_side)
                settle = k + cfg.ticks(cfg.settle_time)
                self._stand_knots = ([k, settle], [sup, self._mid(self.feet)])
                self.next_start = defer if self.pending else None
            else:
                self.next_start = k
        due = self.next_start is not None and k >= self.next_start
        if self.active is None and self.pending and due:
            fs = self.pending.pop(0)
            if measured is not None and not touchdown:  # first step from standing
                correction, moved = self._reanchor(fs.support, measured)
            self.active = _Step(
                self.steps_started,
                fs,
                k,
                moved(old_ref.at(k)),
                self._resolve_landing(fs, self.feet),
            )
            self.steps_started += 1
            self.next_start = None
            started = dirty = True
        a = self.active
        if a is not None and k == a.start + cfg.n_ds:  # liftoff: plan the swing
            a.landing = self._resolve_landing(a.footstep, self.feet)
            a.swing = SwingTrajectory(
                self.feet[a.swing_side],
                a.landing,
                cfg.n_ss * cfg.dt,
                cfg.step_height,
                cfg.ground_z,
            )
            liftoff = dirty = True
        if dirty:
            self._ref = self._rebuild()

        n = self.gains.horizon
        ref = self._ref.window(k, n + 1)
        ref_now = ref[0]
        self.preview.step(ref_now, ref[1:])
        self.tick_count = k + 1
        return self._sample(k, ref_now, started, liftoff, touchdown, correction, measured)

    def _reanchor(
        self, anchor: str, measured: Stance
    ) -> tuple[tuple[float, float, float], Callable[[np.ndarray], tuple[float, float]]]:
        """Carry the plan onto the measured `anchor` sole: the COM state moves by the rigid 2-D
        transform taking the planned anchor sole onto the measured one, so the COM seen from
        the support foot -- what the joints realise -- does not jump; both soles become the
        measured ones. Returns the correction (dx, dy, dyaw) and the point transform."""
        planned = self.feet[anchor]
        m = Pose2(*measured.foot(anchor))
        rel = relative(m, planned)
        self.preview.transform(rel.theta, (planned.x, planned.y), (m.x, m.y))
        self.feet = {"left": Pose2(*measured.left), "right": Pose2(*measured.right)}
        c, s = math.cos(rel.theta), math.sin(rel.theta)

        def moved(p: np.ndarray) -> tuple[float, float]:
            dx, dy = float(p[0]) - planned.x, float(p[1]) - planned.y
            return (m.x + c * dx - s * dy, m.y + s * dx + c * dy)

        return (m.x - planned.x, m.y - planned.y, rel.theta), moved

    def _corrected_swing(
        self, a: _Step, t: float, measured: Stance | None
    ) -> tuple[float, float, float, float]:
        """Swing sole command at t s after liftoff.

        The joints realise the swing sole RELATIVE to the support sole, so if the support foot
        has slipped (measured != planned) the foot would land off its world target by the slip.
        With `swing_feedback` the command is re-expressed from the measured support sole,
        blended in with the swing's own quintic so it starts at zero and never jumps.

        The correction is clamped to `swing_feedback_limit` (m, rad): it is meant for the
        millimetre slips that decide the landing accuracy. A large slip (a support foot
        spinning) must not be chased: twisting the legs further apart would spin it more.
        """
        assert a.swing is not None
        x, y, z, yaw = a.swing.sample(t)
        if measured is None or not self.config.swing_feedback:
            return x, y, z, yaw
        planned = self.feet[a.support_side]
        real = measured.foot(a.support_side)
        cx, cy, cyaw = compose(planned, relative((x, y, yaw), real))
        dx, dy, dyaw = cx - x, cy - y, wrap_angle(cyaw - yaw)
        lim_xy, lim_yaw = self.config.swing_feedback_limit
        norm = math.hypot(dx, dy)
        if norm > lim_xy:
            dx, dy = dx * lim_xy / norm, dy * lim_xy / norm
        dyaw = max(-lim_yaw, min(lim_yaw, dyaw))
        w, _ = quintic(t / a.swing.duration)
        return x + w * dx, y + w * dy, z, wrap_angle(yaw + w * dyaw)

    def _pelvis_yaw(self, k: int, left_yaw: float, right_yaw: float) -> float:
        """Pelvis yaw (rad): the mean of the soles' yaws, but turned only while both feet are
        down (`pelvis_turn_in_double_support`): held through single support, then blended to
        the new mean over the double support after touchdown -- turning the upper body on one
        foot twists that foot on the ground."""
        cfg = self.config
        target = mean_yaw(left_yaw, right_yaw)
        a = self.active
        if cfg.pelvis_turn_in_double_support:
            if a is not None and a.swing is not None and k >= a.start + cfg.n_ds:
                target = self._last_pelvis_yaw  # single support: hold
            elif self._yaw_from is not None:
                w, _ = quintic((k + 1 - self._yaw_from_tick) / cfg.n_ds)
                target = wrap_angle(self._yaw_from + w * wrap_angle(target - self._yaw_from))
                if w >= 1.0:
                    self._yaw_from = None
        self._last_pelvis_yaw = target
        return target

    def _sample(
        self,
        k: int,
        ref_now: np.ndarray,
        started: bool,
        liftoff: bool,
        touchdown: bool,
        correction: tuple[float, float, float] | None,
        measured: Stance | None,
    ) -> PatternSample:
        cfg = self.config
        gz = cfg.ground_z
        soles = {s: (p.x, p.y, gz, p.theta) for s, p in self.feet.items()}
        a = self.active
        phase: Phase = "stand"
        support: Side | None = None
        if a is not None:
            support = a.support_side
            if a.swing is not None and k >= a.start + cfg.n_ds:
                phase = "single"
                t_sw = (k + 1 - a.start - cfg.n_ds) * cfg.dt
                soles[a.swing_side] = self._corrected_swing(a, t_sw, measured)
            else:
                phase = "double"
        idle = self.active is None and not self.pending
        wants = started or (idle and k % cfg.n_step == 0)
        st = self.preview.state
        zmp = self.preview.zmp()
        left, right = soles["left"], soles["right"]
        return PatternSample(
            tick=k,
            t=(k + 1) * cfg.dt,
            phase=phase,
            support=support,
            step_index=a.index if a is not None else self.steps_started - 1,
            com=(float(st[0, 0]), float(st[0, 1]), gz + cfg.com_height),
            com_vel=(float(st[1, 0]), float(st[1, 1])),
            zmp_ref=(float(ref_now[0]), float(ref_now[1])),
            zmp=(float(zmp[0]), float(zmp[1])),
            pelvis_yaw=self._pelvis_yaw(k, left[3], right[3]),
            left_sole=left,
            right_sole=right,
            step_started=started,
            liftoff=liftoff,
            touchdown=touchdown,
            wants_milestone=wants,
            anchor_correction=correction,
        )
