"""The one step-acceptance policy: `judge`'s table, and `StepAcceptance` on a real generator."""

from __future__ import annotations

from dataclasses import replace

import pytest

from planar import Pose2, compose
from services.pattern_generator.acceptance import QueueView, StepAcceptance, judge
from services.pattern_generator.footstep import Footstep
from services.pattern_generator.generator import PatternGenerator
from services.simulation import plans

START = plans.canonical(Pose2(0.0, 0.0, 0.0))
STEPS = plans.straight(START, 4, 0.05)  # step 0 (left swing) runs ticks 101-200, then right
STANDING = QueueView(stepping=False, late=False, queued=None)
STEPPING = QueueView(stepping=True, late=False, queued="right")


@pytest.mark.parametrize(
    ("view", "support", "outcome"),
    [
        (STANDING, "left", "taken"),  # a first step
        (STANDING, None, "taken"),
        (replace(STANDING, queued="left"), "right", "taken"),  # its start is far: swap it
        (replace(STANDING, queued="left", late=True), "right", "refused"),  # about to start
        (replace(STANDING, queued="left", late=True), None, "refused"),
        (replace(STANDING, queued="left", late=True), "left", "taken"),  # a new landing
        (STEPPING, "right", "taken"),  # same support foot: its ZMP comes a step later
        (replace(STEPPING, late=True), "right", "taken"),
        (STEPPING, "left", "refused"),  # the COM already heads for the queued support
        (STEPPING, None, "taken"),  # an early stop
        (replace(STEPPING, late=True), None, "refused"),  # too late to stop
        (replace(STEPPING, queued=None), "left", "taken"),  # a stop planned, early: go on
        (replace(STEPPING, queued=None, late=True), "left", "deferred"),  # stop, stand, step
        (replace(STEPPING, queued=None, late=True), None, "taken"),
        (replace(STEPPING, deferred=True), "left", "deferred"),  # still after the stop
        (replace(STEPPING, deferred=True), None, "taken"),  # the deferred step cancelled
        # The same foot twice (support of the step in progress): stop on both feet first.
        (replace(STEPPING, queued=None, active="left"), "left", "deferred"),
        (replace(STEPPING, queued=None, active="left"), "right", "taken"),  # alternating
        (replace(STEPPING, active="left"), "left", "refused"),  # a swap of the queued one
    ],
)
def test_judge(view: QueueView, support: str | None, outcome: str) -> None:
    assert judge(view, support) == outcome  # type: ignore[arg-type]


def walked_to(tick: int) -> PatternGenerator:
    """A generator at `tick`, each step of STEPS submitted when it asks for one."""
    pg = PatternGenerator(START)
    it = iter(STEPS)
    while pg.tick_count < tick:
        if pg.tick().wants_milestone:
            pg.submit(next(it, None))
    assert pg.active is not None and pg.active.index == 0 and len(pg.pending) == 1
    return pg


def test_a_negligible_step_is_a_stop_and_a_refused_stop_steps_in_place() -> None:
    accept = StepAcceptance()
    pg = walked_to(101 + 5)  # 0.475 s left in step 0: a stop may still come
    base = pg.base_stance()
    in_place = Footstep("right", base.left, compose(base.right, (0.002, 0.0, 0.0)))
    taken = accept.offer(pg, in_place)
    assert taken.outcome == "taken" and taken.submitted is None and taken.stands
    assert pg.pending == []
    pg = walked_to(101 + 30)  # 0.35 s left: too late to stop, so the step is taken
    taken = accept.offer(pg, in_place)
    assert taken.outcome == "taken" and taken.submitted == in_place and not taken.stands
    assert pg.pending == [in_place]
    swapped = Footstep("left", compose(base.left, (0.03, 0.0, 0.0)), base.right)
    refused = accept.offer(pg, swapped)
    assert refused.outcome == "refused" and not refused.stands and pg.pending == [in_place]
    assert (accept.refused, accept.deferred) == (1, 0)


def test_a_step_after_a_planned_stop_is_deferred_and_counted() -> None:
    accept = StepAcceptance()
    pg = walked_to(101 + 5)
    assert accept.offer(pg, None).stands
    for _ in range(30):  # now within lock_time of the end of step 0
        pg.tick()
    deferred = accept.offer(pg, STEPS[1])
    assert deferred.outcome == "deferred" and not deferred.stands
    assert (accept.refused, accept.deferred) == (0, 1)
