"""The operator's inputs drive the real stack: router, robot (PyBullet), pattern generator
and navigator, each its own process, zenoh on loopback with scouting off. A held key in a
pty, then a FIFO joystick's stick, walks the robot forward; letting go stands it within
three steps (the key timeout, the step in progress, the locked next one).

One stack serves the module; the second test starts where the first left the robot.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import pytest

from operator_cli.joystick.events import AXIS_MAX
from schemas import STOP_KEY, RobotState, StopCommand
from services.common.bus import ZenohBus
from tests.processes import client_bus, stack_robot_states, stop, walking_stack
from tests.pty_operator import KeyRepeater, PtyOperator
from tests.test_bus import Inbox, free_tcp_endpoint, wait_until
from tests.test_operator_joystick import Pad, axis, initial_state, start_joystick_operator

PATIENCE_S = 60.0  # wall s: a safety net, not a performance claim
WALKED_M = 0.15  # how far the held input must carry the robot (a few steps at a full stick)
# After the release: the key timeout (0.5 s, one step period) or none for a stick, the step
# in progress and the locked next step, as for the dead-man; a full stick is < 0.09 m a step.
STEP_BOUND_M = 3 * 0.09
STANDING_STATES = 200  # robot states (1 s at 200 Hz) on the same step: it has stopped


@dataclass
class Stack:
    router: str
    bus: ZenohBus
    states: Inbox
    stops: Inbox


@pytest.fixture(scope="module")
def stack() -> Iterator[Stack]:
    router = free_tcp_endpoint()
    processes = walking_stack(router, ("--speed", "1"))
    try:
        with client_bus(router) as bus:
            states, stops = stack_robot_states(bus, PATIENCE_S), Inbox()
            bus.subscribe(STOP_KEY, stops)
            assert wait_until(lambda: len(states.items) > 10, PATIENCE_S)
            yield Stack(router, bus, states, stops)
    finally:
        stop(processes)


def walk_and_release(stack: Stack, hold: Callable[[], None], release: Callable[[], None]) -> str:
    """Hold an input until the robot walked WALKED_M forward, release it, check it stands."""
    assert wait_until(lambda: _stands_still(stack.states), PATIENCE_S), _latest(stack.states)
    start = _latest(stack.states)
    stops_before = len(stack.stops.items)
    hold()
    try:
        assert wait_until(
            lambda: _latest(stack.states).base[0] > start.base[0] + WALKED_M, PATIENCE_S
        ), _latest(stack.states)
    finally:
        release()
    released = _latest(stack.states)
    # The navigator stops on the centred stick (and says so on railstep/stop).
    assert wait_until(lambda: _navigator_stopped(stack.stops, stops_before), PATIENCE_S), (
        stack.stops.messages()
    )
    assert wait_until(lambda: _stands_still(stack.states), PATIENCE_S), _latest(stack.states)
    final = _latest(stack.states)
    assert not any(m.fallen for m in stack.states.messages() if isinstance(m, RobotState))
    assert final.step > start.step
    assert final.base[0] - released.base[0] < STEP_BOUND_M
    # Straight ahead: forward in the world's x (the robot faces +x).
    assert abs(final.base[1] - start.base[1]) < 0.05
    assert abs(math.remainder(final.base[5] - start.base[5], math.tau)) < 0.1
    return (
        f"walked {released.base[0] - start.base[0]:.3f} m, "
        f"{final.base[0] - released.base[0]:.3f} m more after the release, "
        f"steps {start.step} -> {released.step} -> {final.step}"
    )


def test_holding_i_in_a_pty_walks_the_robot_forward_and_letting_go_stands_it(stack):
    operator = PtyOperator(stack.router, "--speed", "1.0")
    try:
        assert stack.bus.wait_for_services(["operator"], PATIENCE_S)
        operator.wait_for_text("navigator, operator, pattern-generator, robot")
        held: list[KeyRepeater] = []
        figures = walk_and_release(
            stack,
            lambda: held.append(KeyRepeater(operator, b"i")),
            lambda: held[0].release(),
        )
        print(f"held key: {figures}")
        operator.send(b"q")
        assert operator.wait() == 0
    finally:
        operator.close()
    assert stack.bus.wait_for_services_gone(["operator"], PATIENCE_S)


def test_a_fifo_joystick_pushed_forward_walks_the_robot_and_centred_stands_it(stack, tmp_path):
    device = str(tmp_path / "js0")
    os.mkfifo(device)
    process = start_joystick_operator(stack.router, device)
    try:
        pad = Pad(device)
        assert stack.bus.wait_for_services(["operator"], PATIENCE_S)
        pad.send(*initial_state())
        figures = walk_and_release(
            stack,
            lambda: pad.send(axis(1, -AXIS_MAX)),  # left stick all the way up
            lambda: pad.send(axis(1, 0)),
        )
        print(f"joystick: {figures}")
        pad.unplug()
        assert process.wait(PATIENCE_S) == 0
    finally:
        if process.poll() is None:
            process.kill()
        process.wait()


def _latest(states: Inbox) -> RobotState:
    return next(m for m in reversed(states.messages()) if isinstance(m, RobotState))


def _navigator_stopped(stops: Inbox, since: int) -> bool:
    return any(
        isinstance(m, StopCommand) and m.source == "navigator" and "stick released" in m.reason
        for m in stops.messages()[since:]
    )


def _stands_still(states: Inbox) -> bool:
    recent = [m for m in states.messages()[-STANDING_STATES:] if isinstance(m, RobotState)]
    return (
        len(recent) == STANDING_STATES
        and not any(s.walking for s in recent)
        and len({s.step for s in recent}) == 1
    )


pytestmark = pytest.mark.timeout(240)
