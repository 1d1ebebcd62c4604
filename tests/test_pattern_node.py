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


def _walking_states(node: PatternGeneratorNode, ticks: int, vx: float = 0.1) -> list:
    """``node`` fed ``ticks`` standing states whose pelvis slides at ``vx`` (m/s), each
    milestone of a 5 cm step forward given as soon as it is asked for, except for the request
    of the (re)start (with a lookahead it comes after more pattern ticks): (pattern sample,
    step requests asked for) after each state."""
    seen = []
    for k in range(ticks):
        t = k * 0.005
        state = _state(t).model_copy(update={"base": (vx * t, 0.0, 0.2, 0.0, 0.0, 0.0)})
        out = node.on_robot_state(state)
        asked = [m.i for m in out if isinstance(m, StepRequest) and k > 0]
        for i in asked:
            x = 0.05 * (i + 1)
            left, right = ((x, 0.044, 0.0), (x - 0.05, -0.044, 0.0)) if i % 2 == 0 else (
                (x - 0.05, 0.044, 0.0), (x, -0.044, 0.0))  # fmt: skip
            node.on_milestone(_milestone(i, "left" if i % 2 == 0 else "right", left, right))
        seen.append((node.last_sample, asked))
    return seen


def test_with_a_lookahead_each_state_gets_the_pattern_lockstep_gives_the_state_after() -> None:
    # At command lag 1 the answer to state k executes one tick later than lockstep's would,
    # so it must be the pattern lockstep samples for state k + 1 (schemas/control_link.py).
    lockstep = _walking_states(PatternGeneratorNode(), 400)
    ahead = _walking_states(PatternGeneratorNode(lookahead=1), 399)
    for k, (sample, _asked) in enumerate(ahead):
        assert sample.tick == lockstep[k + 1][0].tick
        assert sample.com == lockstep[k + 1][0].com
        assert sample.left_sole == lockstep[k + 1][0].left_sole
        assert sample.right_sole == lockstep[k + 1][0].right_sole
    assert [a for _s, a in ahead if a] == [a for _s, a in lockstep[1:] if a]
    assert sum(len(a) for _s, a in lockstep) >= 3  # it walked steps, not only stood


def test_the_measured_pelvis_is_extrapolated_by_the_lookahead_for_the_feedback() -> None:
    from services.pattern_generator.node import extrapolated_pelvis

    state = _state(0.010).model_copy(update={"base": (0.012, -0.004, 0.2, 0.01, 0.02, 0.3)})
    ahead = extrapolated_pelvis(state, (0.005, 0.010, -0.003, 0.2), 0.005)
    assert ahead[:2] == pytest.approx((0.014, -0.005), abs=1e-12)
    assert ahead[2:] == state.base[2:]  # height and attitude as measured
    assert extrapolated_pelvis(state, (0.010, 0.0, 0.0), 0.005) == state.base  # no older state


def test_a_lookahead_change_moves_the_pattern_to_it_over_the_next_states() -> None:
    node = PatternGeneratorNode()
    node.on_robot_state(_state(0.0))
    node.on_robot_state(_state(0.005))
    node.set_lookahead(2)  # a control link at lag 2 came up
    node.on_robot_state(_state(0.010))
    assert node.pg is not None and node.pg.tick_count == 5  # 3 states + 2 ahead
    node.set_lookahead(0)  # back to the bus
    assert node.on_robot_state(_state(0.015)) == []  # two ticks ahead already: none to run
    node.on_robot_state(_state(0.020))
    assert node.pg.tick_count == 5
    node.on_robot_state(_state(0.025))
    assert node.pg.tick_count == 6
    with pytest.raises(ValueError, match="lookahead"):
        node.set_lookahead(-1)


def test_a_step_request_mid_walk_stays_unanswered_until_its_milestone_comes() -> None:
    """A request made at a step start is `unanswered` (its index and robot time) until its
    milestone comes, which it must within `answer_budget_s` (0.04 s, two ticks before the
    lock); requests made while standing never are (a late answer only starts later)."""
    stack = Lockstep(kinematic_backend.KinematicBackend())
    pgn = stack.pgn
    assert pgn is not None and pgn.answer_budget_s == pytest.approx(0.04)
    stack.send_target(Target(t=0.0, x=0.3, y=0.0, theta=0.0, source="test"))
    while not any(s.walking for s in stack.states):
        stack.tick()
        assert pgn.unanswered is None
    standing = len(stack.requests)
    # The next request made mid-walk, held from the navigator.
    answer = stack.nav.on_step_request
    held: list[StepRequest] = []
    stack.nav.on_step_request = lambda request: held.append(request) or []  # type: ignore[method-assign]
    while not held:
        stack.tick()
    request = held[0]
    assert len(stack.requests) > standing
    assert pgn.unanswered == (request.i, request.t)
    stack.tick()  # still missing a tick later
    assert pgn.unanswered == (request.i, request.t)
    for milestone in answer(request):
        pgn.on_milestone(milestone)
    assert pgn.unanswered is None
    assert pgn.deferred == 0
