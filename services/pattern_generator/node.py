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
import math
from typing import Any

from planar import Pose2, Stance, wrap_angle
from robot_sim import model
from schemas import JointCommand, Milestone, RobotState, StepRequest
from services.pattern_generator.footstep import footstep_from_milestone
from services.pattern_generator.generator import PatternConfig, PatternGenerator, PatternSample
from services.pattern_generator.measured_com import measured_com_xy
from services.pattern_generator.walk import (
    PELVIS_GAIN,
    JointCommander,
    default_config,
    negligible_step,
)

logger = logging.getLogger("railstep.pattern_generator")

#: A robot-time gap longer than this (s) between two states restarts the pattern, as does time
#: going back (a robot reset). Shorter gaps -- this process stalled, states dropped -- are
#: caught up tick by tick: restarting mid-step would take a lifted foot for a planted one.
MAX_GAP_S = 1.0


def stance_of(state: RobotState) -> Stance:
    """Measured soles of a RobotState as a Stance (x, y, yaw; world)."""
    lf, rf = state.left_foot, state.right_foot
    return Stance(Pose2(lf[0], lf[1], wrap_angle(lf[3])), Pose2(rf[0], rf[1], wrap_angle(rf[3])))


class PatternGeneratorNode:
    """Owns a PatternGenerator; `on_robot_state` ticks it, `on_milestone` feeds it."""

    def __init__(
        self,
        config: PatternConfig | None = None,
        min_step: tuple[float, float] = (0.003, math.radians(1.0)),
        pelvis_gain: float = PELVIS_GAIN,
    ) -> None:
        self.config = config or default_config()
        self.pelvis_gain = pelvis_gain
        self.min_step = min_step
        self.pg: PatternGenerator | None = None
        self.command = JointCommander(pelvis_gain=pelvis_gain)
        self.seq = 0
        self.last_t: float | None = None
        self.last_sample: PatternSample | None = None
        self.refused = 0
        self.deferred = 0
        self.restarts = 0
        self.missed_ticks = 0  # 5 ms ticks whose state never came (or came too late to answer)
        self._missed_reported = 0
        self._robot_held = False  # the last state said the robot's watchdog was in control
        self._waiting_for_hold = False  # started while the robot walks someone else's step

    @property
    def next_index(self) -> int | None:
        """Index of the next step that has not started (what a milestone may still change)."""
        return None if self.pg is None else self.pg.steps_started

    def on_milestone(self, milestone: Milestone | Any) -> bool:
        """Take a milestone for the next step not started; False (refused) otherwise."""
        if self.pg is None or milestone.i != self.pg.steps_started:
            self.refused += 1
            logger.debug("milestone %s refused: next step not started is %s", milestone.i,
                         self.next_index)  # fmt: skip
            return False
        fs = footstep_from_milestone(milestone)
        negligible = fs is not None and negligible_step(fs, self.pg.base_stance(), self.min_step)
        outcome = self.pg.submit(None if negligible else fs)  # no step worth taking: stand
        if outcome == "refused" and negligible:
            # Too late to stop: step in place rather than keep a step the navigator no longer
            # wants (kept, it walked a 7 cm toed-out step and back on one foot, and fell).
            outcome = self.pg.submit(fs)
        if outcome == "refused":
            self.refused += 1
            logger.info("milestone %s refused: too late to change the next step", milestone.i)
            return False
        if outcome == "deferred":
            self.deferred += 1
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
        dt = self.config.dt
        measured = stance_of(state)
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
            self.command = JointCommander(pelvis_gain=self.pelvis_gain)
            ticks = 1
        else:
            ticks = max(0, round(gap / dt))  # states may come late or be dropped: catch up
            if ticks > 1:  # never answered those: the command goes out stamped for now only
                self.missed_ticks += ticks - 1
                if self.missed_ticks >= 2 * max(1, self._missed_reported):
                    self._missed_reported = self.missed_ticks
                    logger.warning(
                        "missed %d ticks of 5 ms so far (overload or lost states)",
                        self.missed_ticks,
                    )
        self.last_t, self._robot_held = state.t, state.holding
        out: list[JointCommand | StepRequest] = []
        pg = self.pg
        asked = False
        for _ in range(ticks):
            sample = pg.tick(measured)
            self.last_sample = sample
            asked = asked or sample.wants_milestone
        if ticks == 0 or self.last_sample is None:
            return out
        sample = self.last_sample
        try:
            q = self.command(sample, state.base)
        except ValueError as error:  # no previous command to keep (UnreachableError included)
            logger.warning("no joint command at %.3f s: %s", state.t, error)
            return out
        out.append(
            JointCommand(
                t=state.t,
                names=model.JOINT_NAMES,
                positions=tuple(float(v) for v in q),
                seq=self.seq,
                step=max(0, sample.step_index),
                walking=pg.active is not None,
            )
        )
        self.seq += 1
        if asked and not state.holding:
            base = pg.base_stance()
            out.append(
                StepRequest(
                    t=state.t,
                    i=pg.steps_started + len(pg.pending),
                    left=tuple(float(v) for v in base.left),
                    right=tuple(float(v) for v in base.right),
                )
            )
        return out
