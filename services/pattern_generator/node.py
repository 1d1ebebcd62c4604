"""The pattern generator service's core: robot states and milestones in; joint commands and step
requests out.

No Zenoh and no clock: the robot's measured state drives the ticks (one pattern tick per 5 ms
of robot time, so the preview model's dt is the robot's), and every message is stamped with
robot time. At each step start the node asks the navigator for the next step (`StepRequest`
i, from the feet it will stand on: the support foot as measured, the swing foot at its landing
target); a `Milestone` for i replaces the next step as long as step i has not started -- the
step in progress is never rewritten -- and one for a step already started is refused.
"""

from __future__ import annotations

import logging
from typing import Any

from planar import Stance
from robot_sim import model
from schemas import JointCommand, Milestone, RobotState, StepRequest
from services.pattern_generator.acceptance import MIN_STEP, StepAcceptance
from services.pattern_generator.commander import (
    PELVIS_GAIN,
    TILT_GAIN,
    JointCommander,
    default_config,
)
from services.pattern_generator.config import PatternConfig, PatternSample
from services.pattern_generator.footstep import footstep_from_milestone, stance_from_soles
from services.pattern_generator.generator import PatternGenerator
from services.pattern_generator.measured_com import measured_com_xy

logger = logging.getLogger("railstep.pattern_generator")

#: A robot-time gap longer than this (s) between two states restarts the pattern, as does time
#: going back (a robot reset). Shorter gaps -- this process stalled, states dropped -- are
#: caught up tick by tick: restarting mid-step would take a lifted foot for a planted one.
MAX_GAP_S = 1.0


def stance_of(state: RobotState) -> Stance:
    """Measured soles of a RobotState as a Stance (x, y, yaw; world)."""
    return stance_from_soles(state.left_foot, state.right_foot)


def extrapolated_pelvis(
    state: RobotState, previous: tuple[float, ...], ahead_s: float
) -> tuple[float, ...]:
    """`state`'s measured pelvis (x, y, z, roll, pitch, yaw; world, m and rad) ``ahead_s``
    seconds later: x and y moved on at their velocity since ``previous`` (its robot time t,
    then its pelvis), the rest as measured (the pelvis feedback uses x and y only); as measured
    when ``previous`` is not older than ``state``."""
    dt = state.t - previous[0]
    if dt <= 0.0:
        return state.base
    x, y, *rest = state.base
    ahead = ahead_s / dt
    return (x + ahead * (x - previous[1]), y + ahead * (y - previous[2]), *rest)


class PatternGeneratorNode:
    """Owns a PatternGenerator; `on_robot_state` ticks it, `on_milestone` feeds it.

    config: the pattern's (its dt, s, is the robot's tick). min_step (m, rad): a milestone
    moving its foot less counts as standing (see StepAcceptance). pelvis_gain, tilt_gain: see
    JointCommander. lookahead (ticks, >= 0): the robot executes the answer to a state this
    many ticks after the tick that follows it (its command lag, `schemas.control_link`), so
    the pattern runs that far ahead of the state's time and the measured pelvis the feedback
    compares with is extrapolated as far.
    """

    def __init__(
        self,
        config: PatternConfig | None = None,
        min_step: tuple[float, float] = MIN_STEP,
        pelvis_gain: float = PELVIS_GAIN,
        lookahead: int = 0,
        tilt_gain: float = TILT_GAIN,
    ) -> None:
        if lookahead < 0:
            raise ValueError(f"lookahead must be >= 0 ticks, got {lookahead}")
        self.config = config or default_config()
        self.lookahead = lookahead
        self.pelvis_gain = pelvis_gain
        self.tilt_gain = tilt_gain
        self.accept = StepAcceptance(min_step)
        self.pg: PatternGenerator | None = None
        self.command = JointCommander(pelvis_gain=pelvis_gain, tilt_gain=tilt_gain)
        self.seq = 0
        self.last_t: float | None = None
        self.last_sample: PatternSample | None = None
        self.stale_milestones = 0  # milestones for a step already started (or before any plan)
        self.restarts = 0
        self.missed_ticks = 0  # 5 ms ticks whose state never came (or came too late to answer)
        self._missed_reported = 0
        self._robot_held = False  # the last state said the robot's watchdog was in control
        self._waiting_for_hold = False  # started while the robot walks someone else's step
        self._previous_base: tuple[float, ...] | None = None  # (t, *base) of the last state
        self._shift = 0  # pattern ticks owed (or, negative, run ahead) by a lookahead change
        # (step index, robot s) of a step request made mid-walk whose milestone has not come
        self._unanswered: tuple[int, float] | None = None

    def set_lookahead(self, ticks: int) -> None:
        """The robot's command lag is now ``ticks`` (a new control link, or none: 0); the
        pattern moves to that many ticks ahead over the next states."""
        if ticks < 0:
            raise ValueError(f"lookahead must be >= 0 ticks, got {ticks}")
        self._shift += ticks - self.lookahead
        self.lookahead = ticks

    @property
    def refused(self) -> int:
        """Milestones not taken: for a step already started, or too late to change the next."""
        return self.stale_milestones + self.accept.refused

    @property
    def deferred(self) -> int:
        """Milestones taken after a stop (they came too late to follow directly)."""
        return self.accept.deferred

    @property
    def answer_budget_s(self) -> float:
        """Robot s from a step request made at a step start until its milestone must be in
        (two ticks before the lock of `PatternConfig.lock_time`: 0.04 s of a 0.5 s step): a
        milestone later than that is deferred behind a stop."""
        cfg = self.config
        return (cfg.n_step - cfg.ticks(cfg.lock_time) - 2) * cfg.dt

    @property
    def unanswered(self) -> tuple[int, float] | None:
        """(step index, robot s) of the step request made mid-walk whose milestone has not
        come, or None. Its answer is due within `answer_budget_s`; a driver faster than real
        time holds the robot meanwhile (services.pattern_generator.service.AnswerWait)."""
        return self._unanswered

    @property
    def next_index(self) -> int | None:
        """Index of the next step that has not started (what a milestone may still change)."""
        return None if self.pg is None else self.pg.steps_started

    def on_milestone(self, milestone: Milestone | Any) -> bool:
        """Take a milestone for the next step not started; False (refused) otherwise."""
        if self._unanswered is not None and milestone.i == self._unanswered[0]:
            self._unanswered = None  # answered, in time or not
        if self.pg is None or milestone.i != self.pg.steps_started:
            self.stale_milestones += 1
            logger.debug("milestone %s refused: next step not started is %s", milestone.i,
                         self.next_index)  # fmt: skip
            return False
        outcome = self.accept.offer(self.pg, footstep_from_milestone(milestone)).outcome
        if outcome == "refused":
            logger.info("milestone %s refused: too late to change the next step", milestone.i)
            return False
        if outcome == "deferred":
            logger.info("milestone %s deferred: the robot stops first", milestone.i)
        return True

    def on_robot_state(self, state: RobotState) -> list[JointCommand | StepRequest]:
        """One robot tick measured: advance the pattern to its time; the messages to publish."""
        if state.fallen:
            # Walking on would only thrash a robot on the ground: stop until it stands again,
            # then start afresh from where its feet are (the robot's watchdog holds meanwhile).
            if self.pg is not None:
                logger.error("robot fallen at %.3f s: no more commands until it stands", state.t)
            self.pg, self.last_t, self.last_sample = None, None, None
            self._unanswered = None
            return []
        if self.pg is None and state.walking and not state.holding:
            # A step of a pattern not ours (this process restarted) is under way, perhaps a
            # sole in the air: planning from that would slam it down. The robot's watchdog
            # stands it up once our silence lasts; the plan starts then.
            if not self._waiting_for_hold:
                logger.warning("robot mid-step under another pattern: waiting until it stands")
            self._waiting_for_hold = True
            return []
        self._waiting_for_hold = False
        measured = stance_of(state)
        ticks = self._ticks_due(state, measured)
        self.last_t, self._robot_held = state.t, state.holding
        asked = self._advance(ticks, measured)
        base = self._pelvis_ahead(state)
        if ticks == 0 or self.last_sample is None:
            return []
        return self._messages(state, base, self.last_sample, asked)

    def _pelvis_ahead(self, state: RobotState) -> tuple[float, ...]:
        """The measured pelvis `lookahead` ticks after `state` (`extrapolated_pelvis`; the
        state's own right after a restart)."""
        previous, self._previous_base = self._previous_base, (state.t, *state.base)
        if self.lookahead == 0 or previous is None:
            return state.base
        return extrapolated_pelvis(state, previous, self.lookahead * self.config.dt)

    def _ticks_due(self, state: RobotState, measured: Stance) -> int:
        """Pattern ticks to run for `state`: 1 + lookahead after a (re)start (the pattern then
        runs lookahead ticks ahead of the robot), else the robot time since the last state in
        ticks (states may come late or be dropped: catch up)."""
        gap = None if self.last_t is None else state.t - self.last_t
        # While the robot's watchdog is in control (and on the tick it hands back) the plan no
        # longer drives it: start afresh from the measured state, so the pattern that takes
        # over starts from where the robot stands. Its steps are asked for once it has.
        held = state.holding or self._robot_held
        if self.pg is None or gap is None or gap < 0.0 or gap > MAX_GAP_S or held:
            if self.pg is not None and not self._robot_held:
                self.restarts += 1
                reason = "the robot's watchdog took over" if state.holding else "robot time jumped"
                logger.warning("%s (gap %s s): pattern restarted", reason, gap)
            self.pg = PatternGenerator(measured, self.config, com_xy=measured_com_xy(state))
            self._unanswered = None
            self.command = JointCommander(pelvis_gain=self.pelvis_gain, tilt_gain=self.tilt_gain)
            self._previous_base, self._shift = None, 0
            return 1 + self.lookahead
        ticks = max(0, round(gap / self.config.dt))
        if ticks > 1:  # never answered those: the command goes out stamped for now only
            self._count_missed(ticks - 1)
        shifted = ticks + self._shift
        ticks = max(0, shifted)
        self._shift = shifted - ticks
        return ticks

    def _count_missed(self, missed: int) -> None:
        """Count ticks never answered; warn each time the total doubles."""
        self.missed_ticks += missed
        if self.missed_ticks >= 2 * max(1, self._missed_reported):
            self._missed_reported = self.missed_ticks
            logger.warning(
                "missed %d ticks of 5 ms so far (overload or lost states)", self.missed_ticks
            )

    def _advance(self, ticks: int, measured: Stance) -> bool:
        """Run the pattern `ticks` ticks on the measured soles; whether it asked for a step."""
        assert self.pg is not None
        asked = False
        for _ in range(ticks):
            sample = self.pg.tick(measured)
            self.last_sample = sample
            asked = asked or sample.wants_milestone
        return asked

    def _messages(
        self, state: RobotState, base: tuple[float, ...], sample: PatternSample, asked: bool
    ) -> list[JointCommand | StepRequest]:
        """The joint command for `sample` with the pelvis feedback on `base` (none if the IK
        has none), and the step request."""
        pg = self.pg
        assert pg is not None
        try:
            q = self.command.joint_targets(sample, base)
        except ValueError as error:  # no previous command to keep (UnreachableError included)
            logger.warning("no joint command at %.3f s: %s", state.t, error)
            return []
        out: list[JointCommand | StepRequest] = [
            JointCommand(
                t=state.t,
                names=model.JOINT_NAMES,
                positions=q,
                seq=self.seq,
                step=max(0, sample.step_index),
                walking=pg.active is not None,
            )
        ]
        self.seq += 1
        if asked and not state.holding:
            base = pg.base_stance()
            request = StepRequest(
                t=state.t,
                i=pg.steps_started + len(pg.pending),
                left=tuple(float(v) for v in base.left),
                right=tuple(float(v) for v in base.right),
            )
            out.append(request)
            # Mid-walk with nothing queued, the answer is the step after this one: it must
            # come before the lock. Standing, a late answer only starts the walk later.
            urgent = pg.active is not None and not pg.pending
            self._unanswered = (request.i, state.t) if urgent else None
        return out
