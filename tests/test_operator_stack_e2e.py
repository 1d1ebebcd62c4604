"""The terminal operator drives the real stack: router, robot (PyBullet), pattern generator
and navigator, each its own process, zenoh on loopback with scouting off. A held key in a
pty walks the robot forward; letting go stands it within three steps
(the key timeout, the step in progress, the locked next one)."""

from __future__ import annotations

import math

import pytest

from schemas import ROBOT_STATE_KEY, STOP_KEY, RobotState, StopCommand
from tests.processes import client_bus, stop, walking_stack
from tests.test_bus import Inbox, free_tcp_endpoint, wait_until
from tests.test_operator_pty import KeyRepeater, PtyOperator

PATIENCE_S = 60.0  # wall s: a safety net, not a performance claim
WALKED_M = 0.15  # how far the held key must carry the robot (a few steps at speed 1.0)
# After the last repeat: the key timeout (0.5 s, one step period), the step in progress and
# the locked next step, as for the dead-man; a full forward stick is < 0.09 m per step.
STEP_BOUND_M = 3 * 0.09
STANDING_STATES = 200  # robot states (1 s at 200 Hz) on the same step: it has stopped


def test_holding_i_walks_the_robot_forward_and_letting_go_stands_it():
    router = free_tcp_endpoint()
    processes = walking_stack(router, ("--speed", "1"))
    operator = None
    try:
        with client_bus(router) as bus:
            assert bus.wait_for_services(["robot", "pattern-generator", "navigator"], PATIENCE_S)
            states, stops = Inbox(), Inbox()
            bus.subscribe(ROBOT_STATE_KEY, states)
            bus.subscribe(STOP_KEY, stops)
            assert wait_until(lambda: len(states.items) > 10, PATIENCE_S)
            start = states.messages()[-1]
            assert not start.walking

            operator = PtyOperator(router, "--speed", "1.0")
            assert bus.wait_for_services(["operator"], PATIENCE_S)
            operator.wait_for_text("navigator, operator, pattern-generator, robot")
            held = KeyRepeater(operator, b"i")
            try:
                assert wait_until(
                    lambda: _latest(states).base[0] > start.base[0] + WALKED_M, PATIENCE_S
                ), _latest(states)
            finally:
                held.release()
            released = _latest(states)

            # The navigator stops on the centred stick (and says so on railstep/stop).
            assert wait_until(lambda: _navigator_stopped(stops), PATIENCE_S), stops.messages()
            assert wait_until(lambda: _stands_still(states), PATIENCE_S), _latest(states)
            final = _latest(states)
            robot_states = [m for m in states.messages() if isinstance(m, RobotState)]
            assert not any(s.fallen for s in robot_states)
            assert final.step > start.step
            assert final.base[0] - released.base[0] < STEP_BOUND_M
            # Straight ahead: forward in the world's x (the robot starts facing +x).
            assert abs(final.base[1] - start.base[1]) < 0.05
            assert abs(math.remainder(final.base[5] - start.base[5], math.tau)) < 0.1

            print(
                f"held key: walked {released.base[0] - start.base[0]:.3f} m, "
                f"{final.base[0] - released.base[0]:.3f} m more after the release, "
                f"steps {start.step} -> {released.step} -> {final.step}"
            )
            operator.send(b"q")
            assert operator.wait() == 0
    finally:
        if operator is not None:
            operator.close()
        stop(processes)


def _latest(states: Inbox) -> RobotState:
    return next(m for m in reversed(states.messages()) if isinstance(m, RobotState))


def _navigator_stopped(stops: Inbox) -> bool:
    return any(
        isinstance(m, StopCommand) and m.source == "navigator" and "stick released" in m.reason
        for m in stops.messages()
    )


def _stands_still(states: Inbox) -> bool:
    recent = [m for m in states.messages()[-STANDING_STATES:] if isinstance(m, RobotState)]
    return (
        len(recent) == STANDING_STATES
        and not any(s.walking for s in recent)
        and len({s.step for s in recent}) == 1
    )


pytestmark = pytest.mark.timeout(180)
