"""A walk interrupted by the pattern generator dying or the robot's link going down, in every
phase of a step, on the PyBullet robot: the robot's watchdog sets it down and stands it, and
the pattern that takes over afterwards walks on to the target without a fall.

The service cores run in lockstep in one process (tests/lockstep.py), so each case is exactly
repeatable; the same faults on the real processes are in test_failsafe_kills.py and
test_failsafe_network.py (slow suite).
"""

from __future__ import annotations

import math

import pytest

from schemas import Target
from services.pattern_generator.node import stance_of
from services.simulation.plans import body_of
from tests.lockstep import Lockstep

pybullet_backend = pytest.importorskip("robot_sim.pybullet_backend")

TARGET = Target(t=0.0, x=0.3, y=0.2, theta=0.8, source="test")
# Step 1 runs 1.0-1.5 s: double support to 1.1 s, then the swing. The watchdog takes over
# 0.1 s (its timeout) after the last command, so these fault times put its takeover here:
FAULT_AT = {"double_support": 0.92, "early_swing": 1.05, "late_swing": 1.3}


def walk_with_fault(fault: str, phase: str, outage: float) -> tuple[Lockstep, bool]:
    """Walk to TARGET with `fault` ("kill" or "cut") at FAULT_AT[phase] for `outage` s; the
    stack and whether the robot had one sole in the air when its watchdog took over."""
    backend = pybullet_backend.PyBulletBackend()
    try:
        stack = Lockstep(backend)
        stack.send_target(TARGET)
        stack.run(FAULT_AT[phase])
        if fault == "kill":
            stack.kill_pattern_generator()
        else:
            stack.link_up = False
        while not stack.tick().holding:
            pass
        contacts = stack.states[-1].contacts
        one_foot = not (contacts.left and contacts.right)
        stack.run(FAULT_AT[phase] + outage - stack.t)
        if fault == "kill":
            stack.restart_pattern_generator()  # the navigator keeps its target
        else:
            stack.link_up = True
        stack.run(14.0)
        return stack, one_foot
    finally:
        backend.close()


def assert_walked_on_to_the_target(stack: Lockstep) -> None:
    final = stack.states[-1]
    assert not any(s.fallen for s in stack.states), f"fell at {final.t:.2f} s"
    body = body_of(stance_of(final))
    assert math.hypot(body.x - TARGET.x, body.y - TARGET.y) <= 0.015, body
    assert abs(body.theta - TARGET.theta) <= math.radians(3.0), body
    assert stack.core.counters.holds == 1 and not final.holding


@pytest.mark.parametrize("outage", [0.3, 3.0], ids=["restarted_in_0.3s", "restarted_in_3s"])
@pytest.mark.parametrize("phase", list(FAULT_AT))
def test_pattern_generator_killed_mid_step_the_robot_stands_and_the_new_one_walks_on(
    phase: str, outage: float
) -> None:
    stack, one_foot = walk_with_fault("kill", phase, outage)
    assert one_foot == (phase != "double_support")
    assert_walked_on_to_the_target(stack)
    if outage < 1.0:  # back before the robot stood: its commands waited
        assert stack.core.counters.deferred > 0


@pytest.mark.parametrize("outage", [1.0, 15.0], ids=["cut_1s", "cut_15s"])
def test_robot_link_cut_mid_swing_the_robot_stands_and_walks_on_when_it_returns(
    outage: float,
) -> None:
    stack, one_foot = walk_with_fault("cut", "late_swing", outage)
    assert one_foot
    assert_walked_on_to_the_target(stack)
