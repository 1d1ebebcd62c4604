"""A fallen robot gets no more steps from the pattern generator, until it stands again."""

from __future__ import annotations

import pytest

from schemas import Contacts, JointCommand, RobotState, StepRequest
from services.pattern_generator.measured_com import measured_com_xy
from services.pattern_generator.node import PatternGeneratorNode


def state(t: float, fallen: bool) -> RobotState:
    return RobotState(
        t=t,
        base=(0.0, 0.0, 0.231 if not fallen else 0.05, 0.0, 0.0, 0.0),
        left_foot=(0.0, 0.044, 0.0, 0.0),
        right_foot=(0.0, -0.044, 0.0, 0.0),
        contacts=Contacts(left=True, right=True),
        cop=None,
        fallen=fallen,
        step=0,
    )


def test_a_fallen_robot_gets_no_command_and_a_standing_one_gets_them_again():
    node = PatternGeneratorNode()
    upright = [node.on_robot_state(state(0.005 * k, False)) for k in range(1, 5)]
    assert all(any(isinstance(m, JointCommand) for m in out) for out in upright)
    assert [node.on_robot_state(state(0.025 + 0.005 * k, True)) for k in range(20)] == [[]] * 20
    back = node.on_robot_state(state(1.0, False))
    assert any(isinstance(m, JointCommand) for m in back)


def test_missed_ticks_are_counted_and_the_command_is_stamped_for_the_newest_state(caplog):
    node = PatternGeneratorNode()
    for k in range(1, 5):
        node.on_robot_state(state(0.005 * k, False))
    late = node.on_robot_state(state(0.005 * 10, False))  # five states never came
    [command] = [m for m in late if isinstance(m, JointCommand)]
    assert command.t == 0.05  # answers the newest state, never an old tick as if on time
    assert node.missed_ticks == 5
    assert "missed 5 ticks" in caplog.text


def test_while_the_robot_holds_the_plan_restarts_from_where_it_stands_and_asks_after():
    node = PatternGeneratorNode()
    for k in range(1, 5):
        node.on_robot_state(state(0.005 * k, False))
    walking_plan = node.pg
    # The robot's watchdog took over, its COM left of the feet midpoint (pelvis 2 cm left).
    leaning = {"base": (0.0, 0.02, 0.231, 0.0, 0.0, 0.0), "holding": True}
    outs = [
        node.on_robot_state(state(0.5 + 0.005 * k, False).model_copy(update=leaning))
        for k in range(10)
    ]
    assert node.pg is not walking_plan and node.restarts == 1  # one restart per hold
    assert all(not any(isinstance(m, StepRequest) for m in out) for out in outs)
    com = measured_com_xy(state(0.5, False).model_copy(update=leaning))
    assert com is not None and com[1] > 0.01
    assert node.last_sample.com[:2] == pytest.approx(com, abs=1e-3)  # not the feet midpoint
    # Handed back: a fresh plan from the robot as it stands, which asks for its first step.
    back = node.on_robot_state(state(0.55, False).model_copy(update={"base": leaning["base"]}))
    assert [m.i for m in back if isinstance(m, StepRequest)] == [0]
    assert node.restarts == 1


def test_started_while_the_robot_walks_another_patterns_step_it_waits_for_the_hold(caplog):
    # Found by the kill test: a pattern generator restarted within the robot's 0.1 s timeout
    # planned from a sole still in the air, set it down at once, and the robot fell.
    node = PatternGeneratorNode()
    mid_step = {"walking": True, "contacts": Contacts(left=False, right=True)}
    for k in range(5):
        assert node.on_robot_state(state(3.0 + 0.005 * k, False).model_copy(update=mid_step)) == []
    assert node.pg is None and "waiting until it stands" in caplog.text
    held = state(3.2, False).model_copy(update={"holding": True})
    assert any(isinstance(m, JointCommand) for m in node.on_robot_state(held))
