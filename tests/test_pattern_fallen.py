"""A fallen robot gets no more steps from the pattern generator, until it stands again."""

from __future__ import annotations

from schemas import Contacts, JointCommand, RobotState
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


def test_a_robot_that_held_its_posture_meanwhile_gets_a_fresh_plan(caplog):
    node = PatternGeneratorNode()
    for k in range(1, 5):
        node.on_robot_state(state(0.005 * k, False))
    node.pg.active = object()  # a step in progress, as far as the plan knows
    held = state(0.5, False)  # 0.48 s later, the robot says it is not walking: its watchdog
    node.on_robot_state(held)
    assert node.restarts == 1 and node.pg.active is None
