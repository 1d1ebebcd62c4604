"""Step acceptance: whether a new next step (or a stop) may replace the queued one, and when.

One policy for every way a step comes in: `PatternGenerator.submit` asks `judge`, and the
service node and the offline walker both offer milestones through `StepAcceptance`.

Why late changes are refused or deferred: the preview controller's answer to a new ZMP
destination close ahead is a ZMP far outside the foot (measured: a 15 mm margin left with
0.44 s of notice, none with 0.40 s; swapping the support foot threw the PyBullet robot even
with 0.48 s). So the step in progress is never changed, and late in it (within `lock_time` of
its end) neither is the path of the ZMP it leads into. Pure: no clock, no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, NamedTuple

from planar import Stance
from planar import relative_pose as relative
from services.pattern_generator.footstep import Footstep, Side

if TYPE_CHECKING:
    from services.pattern_generator.generator import PatternGenerator

Submission = Literal["taken", "deferred", "refused"]

#: A milestone moving its swing foot less than this (m, rad) counts as standing.
MIN_STEP: tuple[float, float] = (0.003, math.radians(1.0))


@dataclass(frozen=True)
class QueueView:
    """The plan as step acceptance sees it, at one tick.

    stepping: a step is in progress. late: within `lock_time` of the end of the step in
    progress, or, standing, of the start of the queued first step. queued: support foot of the
    queued next step (None: nothing queued, a stop). deferred: the queued step waits for a stop
    and `start_delay` of standing first.
    """

    stepping: bool
    late: bool
    queued: Side | None
    deferred: bool = False
    active: Side | None = None  # support foot of the step in progress


def judge(view: QueueView, support: Side | None) -> Submission:
    """The outcome of offering a next step on `support` (its support foot; None: a stop).

    - "taken": a new landing on the same support foot (its ZMP comes a step later), a first
      step, or a stop more than `lock_time` before the step in progress ends;
    - "refused" (the queued step stays): a step on the other support foot than the one
      queued, or a stop within `lock_time` of the end;
    - "deferred": a step within `lock_time` of the end where a stop was planned -- the robot
      stops, stands `start_delay` s, then takes it; and, at any time, a step on the support
      foot of the step in progress (the same foot swings twice): directly, the ZMP would never
      leave that support, so the COM stays over it and the landing it heads for may be out of
      the swing leg's reach (the hour soak's fall: a landing 13.7 cm to the side, the leg 2 cm
      short of the ground, then a pirouette on the support foot). Stopping first puts the
      robot on both feet before the same foot lifts again.

    Standing, the same holds for a queued first step within `lock_time` of its start:
    swapping its support foot or cancelling it is refused.
    """
    if not view.stepping:
        swaps = view.queued is not None and support != view.queued
        return "refused" if view.late and swaps else "taken"
    if view.deferred or view.queued is None:  # a stop is planned
        if support is None:
            return "taken"
        same_foot = support == view.active
        return "deferred" if view.late or view.deferred or same_foot else "taken"
    if support is None:
        return "refused" if view.late else "taken"
    # The COM already heads for the queued support foot: never swap it.
    return "refused" if support != view.queued else "taken"


def negligible_step(fs: Footstep, base: Stance, min_step: tuple[float, float] = MIN_STEP) -> bool:
    """`fs` moves its foot less than `min_step` (m, rad) from where `base` has it."""
    d = relative(fs.landing, base.foot(fs.swing))
    return math.hypot(d.x, d.y) < min_step[0] and abs(d.theta) < min_step[1]


class Acceptance(NamedTuple):
    """What became of an offered step: the outcome and what was submitted (None: a stop)."""

    outcome: Submission
    submitted: Footstep | None

    @property
    def stands(self) -> bool:
        """The plan now ends in standing (a stop was taken)."""
        return self.outcome != "refused" and self.submitted is None


class StepAcceptance:
    """Offers milestones to a PatternGenerator as its next step, and counts what happened.

    A step moving its foot less than `min_step` (m, rad) is offered as a stop: with measured
    feet a navigator never sees its goal stance exactly and would otherwise mark time in
    millimetre steps. If that stop is refused (too late) the step is offered as it is: a step
    in place beats keeping a step the navigator no longer wants (kept, it walked a 7 cm
    toed-out step and back on one foot, and fell).
    """

    def __init__(self, min_step: tuple[float, float] = MIN_STEP) -> None:
        self.min_step = min_step
        self.refused = 0  # too late to change the next step: it stayed as planned
        self.deferred = 0  # taken after a stop (they came too late to follow directly)

    def offer(self, pg: PatternGenerator, fs: Footstep | None) -> Acceptance:
        """Submit `fs` (None: stand) as `pg`'s next step; the outcome, counted."""
        negligible = fs is not None and negligible_step(fs, pg.base_stance(), self.min_step)
        submitted = None if negligible else fs
        outcome = pg.submit(submitted)
        if outcome == "refused" and negligible:
            submitted = fs
            outcome = pg.submit(submitted)
        if outcome == "refused":
            self.refused += 1
        elif outcome == "deferred":
            self.deferred += 1
        return Acceptance(outcome, submitted)
