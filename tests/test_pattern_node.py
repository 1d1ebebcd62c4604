"""The pattern generator service core, in process with the robot core and the navigator node."""

from __future__ import annotations

import math

import pytest

from schemas import JointCommand, Milestone, RobotState, StepRequest, Target
from services.pattern_generator.node import PatternGeneratorNode, stance_of
from services.pattern_generator.service import handle
from services.simulation.plans import body_of
from tests.lockstep import Lockstep

kinematic_backend = pytest.importorskip("robot_sim.kinematic_backend")
robot_core = pytest.importorskip("services.robot.core")


def run_stack(target: Target, backend, seconds: float = 12.0):  # type: ignore[no-untyped-def]
    """Robot core, pattern generator node and navigator node, messages passed in lockstep."""
    stack = Lockstep(backend)
    stack.send_target(target)
    stack.run(seconds)
    assert stack.refused == 0
    return stack.core, stack.pgn, stack.requests, stack.states


def test_the_stack_walks_to_the_target_on_the_kinematic_robot() -> None:
    target = Target(t=0.0, x=0.4, y=0.2, theta=0.8, source="test")
    core, pgn, requests, states = run_stack(target, kinematic_backend.KinematicBackend())
    assert not states[-1].fallen
    body = body_of(stance_of(states[-1]))
    assert math.hypot(body.x - 0.4, body.y - 0.2) < 0.005
    assert abs(body.theta - 0.8) < math.radians(1.0)
    # One request per step start, indices in order, then repeated requests while standing.
    idx = [r.i for r in requests]
    assert idx == sorted(idx) and idx[0] == 0
    assert pgn.pg is not None and pgn.pg.steps_started >= 5
    assert core.counters.holds == 0 and core.counters.stale == 0
    assert any(s.walking for s in states) and not states[-1].walking


def _milestone(i: int, swing: str | None, left, right) -> Milestone:  # type: ignore[no-untyped-def]
    return Milestone(t=0.0, i=i, swing=swing, left=left, right=right, com=(0.0, 0.0, 0.0),
                     target=(0.0, 0.0, 0.0), feasible=True, escape=False)  # fmt: skip


def _state(t: float) -> RobotState:
    """Standing on the canonical stance at robot time t."""
    return RobotState(
        t=t,
        base=(0.0, 0.0, 0.2, 0.0, 0.0, 0.0),
        left_foot=(0.0, 0.044, 0.0, 0.0),
        right_foot=(0.0, -0.044, 0.0, 0.0),
        contacts={"left": True, "right": True},
        cop=None,
        fallen=False,
        step=0,
    )


def test_milestones_for_started_steps_are_refused_and_pending_ones_replaced() -> None:
    pgn = PatternGeneratorNode()
    assert not pgn.on_milestone(_milestone(0, "left", (0.05, 0.044, 0.0), (0.0, -0.044, 0.0)))
    out = pgn.on_robot_state(_state(0.0))
    req = [m for m in out if isinstance(m, StepRequest)]
    assert [r.i for r in req] == [0]
    assert pgn.on_milestone(_milestone(0, "left", (0.05, 0.044, 0.0), (0.0, -0.044, 0.0)))
    # The navigator answers again (new target) before step 0 starts: replaces it.
    assert pgn.on_milestone(_milestone(0, "left", (0.03, 0.05, 0.1), (0.0, -0.044, 0.0)))
    assert pgn.pg is not None and pgn.pg.pending[0].left == (0.03, 0.05, 0.1)
    t = 0.0
    while pgn.pg.steps_started == 0:
        t += 0.005
        pgn.on_robot_state(_state(t))
    # Step 0 has started: a late answer for it is refused, the one for step 1 taken.
    assert not pgn.on_milestone(_milestone(0, "left", (0.09, 0.05, 0.0), (0.0, -0.044, 0.0)))
    assert pgn.pg.active is not None and pgn.pg.active.footstep.left == (0.03, 0.05, 0.1)
    assert pgn.on_milestone(_milestone(1, "right", (0.03, 0.05, 0.1), (0.05, -0.04, 0.1)))
    assert pgn.refused == 2


def test_dropped_states_are_caught_up_and_a_reset_restarts_the_pattern() -> None:
    pgn = PatternGeneratorNode()
    pgn.on_robot_state(_state(0.0))
    pgn.on_robot_state(_state(0.05))  # 10 ticks of robot time later
    assert pgn.pg is not None and pgn.pg.tick_count == 11
    pgn.on_robot_state(_state(0.55))  # this process stalled half a second: caught up
    assert pgn.restarts == 0 and pgn.pg.tick_count == 111
    pgn.on_robot_state(_state(0.0))  # robot reset: time went back
    assert pgn.restarts == 1 and pgn.pg.tick_count == 1


def test_the_shell_ticks_on_the_newest_state_and_applies_milestones_in_order() -> None:
    pgn = PatternGeneratorNode()
    first = handle(pgn, [_state(0.0)])
    assert [type(m) for m in first] == [JointCommand, StepRequest]
    batch = [
        _state(0.005),
        _milestone(0, "left", (0.05, 0.044, 0.0), (0.0, -0.044, 0.0)),
        _state(0.010),
    ]
    out = handle(pgn, batch)
    assert [type(m) for m in out] == [JointCommand]
    assert out[0].t == 0.010
    assert pgn.pg is not None and pgn.pg.tick_count == 3 and len(pgn.pg.pending) == 1


def test_a_late_answer_to_stay_put_replaces_the_queued_step_with_one_in_place() -> None:
    # Found by the soak: the navigator re-answered "leave that foot where it is" 0.14 s before
    # the queued 7 cm step started; turned into a stop, that was too late and refused, so the
    # robot took the step nobody wanted any more, then had to step back on the same foot.
    pgn = PatternGeneratorNode()
    t = 0.0
    pgn.on_robot_state(_state(t))
    assert pgn.on_milestone(_milestone(0, "left", (0.03, 0.044, 0.0), (0.0, -0.044, 0.0)))
    while pgn.pg.steps_started == 0:
        t += 0.005
        pgn.on_robot_state(_state(t))
    # Step 0 under way; step 1, a long right step, is queued.
    assert pgn.on_milestone(_milestone(1, "right", (0.03, 0.044, 0.0), (0.08, -0.06, 0.0)))
    step = pgn.pg.active
    while step.start + pgn.config.n_step - pgn.pg.tick_count > pgn.config.ticks(0.2):
        t += 0.005
        pgn.on_robot_state(_state(t))
    # 0.2 s before step 1: "keep the right foot where it is" (within 3 mm and 1 deg of it).
    stay = _milestone(1, "right", (0.03, 0.044, 0.0), (0.002, -0.044, 0.01))
    assert pgn.on_milestone(stay)
    [queued] = pgn.pg.pending
    assert queued.right == (0.002, -0.044, 0.01)
    assert pgn.refused == 0
