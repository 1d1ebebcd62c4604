"""A navigator's goal memory and what a (re)starting navigator does with it (pure: the node,
no bus, no clock): each kind of memory, with and without an operator's dead-man armed."""

from __future__ import annotations

import math

import pytest

from schemas import (
    HEARTBEAT_TIMEOUT_S,
    STEER_TIMEOUT_S,
    Heartbeat,
    HeldStick,
    Milestone,
    NavigatorGoal,
    Steer,
    StopCommand,
)
from services.navigator.node import NavigatorNode, TargetRejected
from tests.test_navigator_node import PARAMS, request, robot_state, target

NOW = 100.0  # the restarted navigator's monotonic clock (s)
BEAT = Heartbeat(t=1.0, source="keyboard", seq=1)


def stick(x: float = 1.0, source: str = "operator") -> Steer:
    return Steer(t=1.0, x=x, y=0.0, yaw=0.0, source=source)


def goal_of(command, *, target=None, stick=None, armed=False, t=0.0) -> NavigatorGoal:
    return NavigatorGoal(t=t, command=command, target=target, stick=stick, deadman_armed=armed)


def walks(replies) -> bool:
    """The replies hold a step that moves a foot."""
    return any(isinstance(m, Milestone) and m.swing is not None for m in replies)


def stands(replies) -> bool:
    """The replies hold a standing (double-support) step."""
    return any(isinstance(m, Milestone) and m.swing is None for m in replies)


# -- the memory a navigator publishes ------------------------------------------------------


def test_the_memory_says_what_the_node_steers_by_and_whether_the_deadman_is_armed():
    node = NavigatorNode(PARAMS)
    assert node.goal(0.0) == goal_of(None)
    node.on_heartbeat(BEAT, now=1.0)
    assert node.goal(0.0) == goal_of(None, armed=True)
    node.on_target(target(1.0, 0.5, 0.25))
    assert node.goal(0.0) == goal_of("target", target=(1.0, 0.5, 0.25), armed=True)
    node.on_step_request(request(1))
    node.on_steer(stick(0.5), now=1.1)
    held = HeldStick(x=0.5, y=0.0, yaw=0.0, source="operator")
    assert node.goal(0.0) == goal_of("steer", stick=held, armed=True)
    node.on_steer(stick(0.5), now=1.2)  # the same stick again: the memory does not change
    assert node.goal(0.0) == goal_of("steer", stick=held, armed=True)
    node.on_stop(StopCommand(t=2.0, source="api"))
    assert node.goal(0.0) == goal_of("stop", armed=True)
    node.on_tick(1.0 + HEARTBEAT_TIMEOUT_S + 0.1)  # the dead-man fires: disarmed
    assert node.goal(0.0) == goal_of("stop")


def test_a_robot_frame_target_is_remembered_resolved_to_world():
    node = NavigatorNode(PARAMS)
    node.on_robot_state(robot_state(1.0, 2.0, math.pi / 2))
    node.on_target(target(0.3, 0.0, 0.5, frame="robot"))
    remembered = node.goal(0.0)
    assert remembered.target == pytest.approx((1.0, 2.3, math.pi / 2 + 0.5))
    fresh = NavigatorNode(PARAMS)  # knows no robot pose, and needs none
    fresh.resume(remembered, age=3.0, now=NOW)
    [step] = fresh.on_step_request(request(1))
    assert step.target == pytest.approx(remembered.target)


# -- what a starting navigator does with it ------------------------------------------------


def test_no_memory_is_nothing_to_do():
    node = NavigatorNode(PARAMS)
    assert node.resume(None, age=0.0, now=NOW) == []
    assert node.on_step_request(request(1)) == []  # waits for an operator
    assert node.goal(0.0) == goal_of(None)


def test_a_remembered_target_is_walked_on():
    node = NavigatorNode(PARAMS)
    assert node.resume(goal_of("target", target=(1.0, 0.0, 0.0)), age=2.0, now=NOW) == []
    [step] = node.on_step_request(request(5))
    assert step.i == 5 and step.swing is not None and step.target == (1.0, 0.0, 0.0)
    assert node.on_tick(NOW + 10.0) == []  # no dead-man was armed: none is now


def test_a_remembered_target_outside_this_workspace_is_refused_and_nothing_resumed():
    node = NavigatorNode(PARAMS, workspace_radius=2.0)
    with pytest.raises(TargetRejected, match="workspace"):
        node.resume(goal_of("target", target=(3.0, 0.0, 0.0)), age=2.0, now=NOW)
    assert node.on_step_request(request(1)) == []
    assert node.goal(0.0) == goal_of(None)


def test_a_remembered_stop_stays_a_stop_in_the_canonical_stance_where_the_feet_are():
    node = NavigatorNode(PARAMS)
    assert node.resume(goal_of("stop"), age=2.0, now=NOW) == []  # no feet known yet
    replies = node.on_step_request(request(3))
    assert stands(replies) and not walks(replies)
    assert node.goal(0.0) == goal_of("stop")


@pytest.mark.parametrize("age", [STEER_TIMEOUT_S + 0.01, 5.0])
def test_a_remembered_stick_older_than_the_steer_timeout_is_a_stop(age):
    node = NavigatorNode(PARAMS)
    held = HeldStick(x=1.0, y=0.0, yaw=0.0, source="operator")
    [announced] = node.resume(goal_of("steer", stick=held), age=age, now=NOW)
    assert isinstance(announced, StopCommand) and announced.source == "navigator"
    assert "stick" in announced.reason  # on railstep/stop, as every stop the navigator decides
    replies = node.on_step_request(request(3))
    assert stands(replies) and not walks(replies)
    assert node.goal(0.0) == goal_of("stop")
    # the operator still holding the stick is a new command: it walks again
    assert walks(node.on_steer(stick(1.0), now=NOW + 0.1))


def test_a_remembered_stick_within_the_steer_timeout_lasts_only_what_is_left_of_it():
    node = NavigatorNode(PARAMS)
    held = HeldStick(x=1.0, y=0.0, yaw=0.0, source="operator")
    age = STEER_TIMEOUT_S / 2
    assert node.resume(goal_of("steer", stick=held), age=age, now=NOW) == []
    assert walks(node.on_step_request(request(1)))
    assert node.on_tick(NOW + STEER_TIMEOUT_S / 2 - 0.01) == []
    announced, *stop = node.on_tick(NOW + STEER_TIMEOUT_S / 2 + 0.01)  # as if never restarted
    assert isinstance(announced, StopCommand) and stands(stop)


def test_an_armed_deadman_holds_a_remembered_target_until_the_operator_beats():
    node = NavigatorNode(PARAMS)
    memory = goal_of("target", target=(1.0, 0.0, 0.0), armed=True)
    assert node.resume(memory, age=2.0, now=NOW) == []
    assert node.on_step_request(request(1)) == []  # no step before the operator is heard
    assert node.goal(0.0) == memory  # a second crash now loses nothing
    assert node.on_tick(NOW + HEARTBEAT_TIMEOUT_S - 0.01) == []
    [step] = node.on_heartbeat(BEAT, now=NOW + HEARTBEAT_TIMEOUT_S - 0.01)
    assert step.swing is not None and step.target == (1.0, 0.0, 0.0)
    assert node.goal(0.0) == memory


def test_an_armed_deadman_with_no_heartbeat_within_its_timeout_stops():
    node = NavigatorNode(PARAMS)
    node.resume(goal_of("target", target=(1.0, 0.0, 0.0), armed=True), age=2.0, now=NOW)
    node.on_step_request(request(1))
    assert node.on_tick(NOW + HEARTBEAT_TIMEOUT_S - 0.01) == []
    announced, *stop = node.on_tick(NOW + HEARTBEAT_TIMEOUT_S + 0.01)
    assert isinstance(announced, StopCommand) and "heartbeat" in announced.reason
    assert stands(stop) and not walks(stop)
    assert node.on_heartbeat(BEAT, now=NOW + 1.0) == []  # the operator back: still a stop
    assert node.goal(0.0) == goal_of("stop", armed=True)


def test_an_armed_deadman_over_a_stop_fires_once_as_it_would_have_in_the_old_navigator():
    node = NavigatorNode(PARAMS)
    assert node.resume(goal_of("stop", armed=True), age=2.0, now=NOW) == []
    [announced, *_] = node.on_tick(NOW + HEARTBEAT_TIMEOUT_S + 0.01)
    assert isinstance(announced, StopCommand)
    assert node.on_tick(NOW + 10.0) == []
    assert node.goal(0.0) == goal_of("stop")


def test_a_command_heard_while_waiting_for_the_operator_wins():
    node = NavigatorNode(PARAMS)
    node.resume(goal_of("target", target=(1.0, 0.0, 0.0), armed=True), age=2.0, now=NOW)
    node.on_step_request(request(1))
    [step] = node.on_target(target(0.0, 1.0))
    assert step.target == (0.0, 1.0, 0.0)
    node.on_heartbeat(BEAT, now=NOW + 0.1)
    assert node.goal(0.0) == goal_of("target", target=(0.0, 1.0, 0.0), armed=True)
    node.on_stop(StopCommand(t=2.0, source="api"))
    assert node.on_heartbeat(BEAT, now=NOW + 0.2) == []  # the remembered target is gone


def test_the_memory_survives_a_chain_of_restarts():
    """Each navigator's memory, taken over by the next one before it heard anything, is the
    same memory: a second crash costs no more than the first."""
    memories = [
        goal_of("target", target=(1.0, -0.5, 0.3), t=1.7e9),
        goal_of("target", target=(1.0, -0.5, 0.3), armed=True, t=1.7e9),
        goal_of("stop", t=1.7e9),
        goal_of("stop", armed=True, t=1.7e9),
        goal_of(None, armed=True, t=1.7e9),
    ]
    for memory in memories:
        node = NavigatorNode(PARAMS)
        node.resume(memory, age=1.0, now=NOW)
        assert node.goal(memory.t) == memory, memory


# -- the shell's publication of the memory (services.navigator.service.GoalMemory) ---------


def test_the_memory_is_put_on_change_and_again_unchanged_every_refresh_period():
    """On a real in-memory bus with a latch: a change is put at once, stamped with the wall
    clock; the same message (stamp and all) again once NAVIGATOR_GOAL_REFRESH_S has passed,
    so a latch that missed it or restarted holds it again; the next navigator reads it."""
    import logging

    from schemas import NAVIGATOR_GOAL_KEY
    from schemas.rates import NAVIGATOR_GOAL_REFRESH_S
    from services.common.bus import InMemoryBus, InMemoryNetwork
    from services.navigator.service import GoalMemory
    from tests.test_bus import Inbox

    network = InMemoryNetwork()
    navigator_bus, holder = InMemoryBus(network), InMemoryBus(network)
    heard = Inbox()
    holder.subscribe(NAVIGATOR_GOAL_KEY, heard)
    node, memory = NavigatorNode(PARAMS), GoalMemory(navigator_bus, logging.getLogger("test"))
    memory.update(node, now=NOW)
    node.on_target(target(1.0, 0.0))
    memory.update(node, now=NOW + 0.1)
    memory.update(node, now=NOW + 0.1 + NAVIGATOR_GOAL_REFRESH_S / 2)  # nothing new
    nothing, walking = heard.messages()
    assert nothing.command is None and walking.command == "target" and walking.t >= nothing.t
    with holder.latch(NAVIGATOR_GOAL_KEY):  # a latch (re)started after the change
        memory.update(node, now=NOW + 0.2 + NAVIGATOR_GOAL_REFRESH_S)
        assert heard.messages()[2:] == [walking]  # the same, stamp included
        next_node = NavigatorNode(PARAMS)
        GoalMemory(InMemoryBus(network), logging.getLogger("test")).resume(next_node, NOW + 5)
        [step] = next_node.on_step_request(request(1))
        assert step.target == (1.0, 0.0, 0.0)
