"""Section IV of the paper, claim by claim (NOTES.md's table), on the navigator core."""

from __future__ import annotations

import math

import pytest

from planar import Pose2, Stance, canonical_stance, poses_close
from services.navigator.paper import paper_scenario
from services.navigator.planner import plan
from services.navigator.stance_check import mirrored_in_support

EXACT = 1e-9


def run(name: str, method: str, *, unbounded: bool = False, steps: int | None = None):
    scenario = paper_scenario(name, unbounded=unbounded)
    return scenario, plan(
        scenario.params, scenario.initial, scenario.targets, steps or scenario.steps, method
    )


def first_canonical_step(scenario, steps) -> int | None:
    goal = canonical_stance(scenario.targets[-1], scenario.params.p_fc, scenario.params.theta_fb)
    for i, m in steps:
        if i >= len(scenario.targets) and stances_equal(m.stance, goal):
            return i
    return None


def stances_equal(a: Stance, b: Stance, tol: float = EXACT) -> bool:
    return poses_close(a.left, b.left, tol) and poses_close(a.right, b.right, tol)


@pytest.mark.parametrize("name", ["fig9_upper", "fig9_lower"])
def test_fig9_proposed_method_reaches_the_canonical_stance_at_step_2(name):
    scenario, steps = run(name, "self-consistent", unbounded=True)
    assert first_canonical_step(scenario, steps) == 2
    assert [m.swing for _, m in steps[:3]] == ["left", "right", None]  # tie: turns left
    i2 = steps[1][1]
    assert poses_close(i2.com, Pose2(0.0, 0.0, math.pi / 2), EXACT)


def test_fig9_proposed_method_reaches_the_same_terminal_stance_from_both_initial_stances():
    _, upper = run("fig9_upper", "self-consistent", unbounded=True)
    _, lower = run("fig9_lower", "self-consistent", unbounded=True)
    assert stances_equal(upper[-1][1].stance, lower[-1][1].stance)
    assert stances_equal(
        upper[-1][1].stance, Stance(Pose2(-0.08, 0, math.pi / 2), Pose2(0.08, 0, math.pi / 2))
    )


def test_fig9_upper_neo_leaves_the_landing_area_as_the_foot_yaw_jumps_by_pi():
    scenario, steps = run("fig9_upper", "neo", steps=4)
    first = steps[0][1]
    assert not first.feasible
    assert abs(abs(mirrored_in_support(first.stance, first.swing).theta) - math.pi) < EXACT
    assert all(not m.feasible for _, m in steps)


def test_fig9_lower_neo_keeps_the_initial_foot_positions():
    scenario, steps = run("fig9_lower", "neo", steps=4)
    for _, m in steps:
        for side in ("left", "right"):
            foot, start = m.stance.foot(side), scenario.initial.foot(side)
            assert (foot.x, foot.y) == pytest.approx((start.x, start.y), abs=EXACT)
        assert m.com.x == pytest.approx(0.0, abs=EXACT) and m.com.y == pytest.approx(0, abs=EXACT)


@pytest.mark.parametrize("name", ["fig9_upper", "fig9_lower"])
def test_fig9_nishiwaki_com_does_not_reach_the_target_within_4_steps(name):
    scenario, steps = run(name, "nishiwaki", unbounded=True, steps=4)
    target = scenario.targets[-1]
    for _, m in steps:
        assert not poses_close(m.com, target, 1e-3)


def test_fig11_proposed_method_reaches_the_final_target_at_step_4_in_canonical_stance():
    scenario, steps = run("fig11", "self-consistent", unbounded=True)
    assert first_canonical_step(scenario, steps) == 4
    for i, m in steps[:3]:  # chases each target with an error at i = 1, 2, 3
        assert not poses_close(m.com, scenario.targets[i - 1], 1e-3)
    assert poses_close(steps[3][1].com, scenario.targets[-1], EXACT)


def test_fig11_proposed_method_is_the_same_with_the_robot_sized_area():
    scenario, steps = run("fig11", "self-consistent")
    assert first_canonical_step(scenario, steps) == 4
    assert all(m.feasible for _, m in steps)


def test_fig11_neo_reaches_every_target_with_an_excess_stride():
    scenario, steps = run("fig11", "neo", steps=3)
    for i, m in steps:
        assert poses_close(m.com, scenario.targets[i - 1], EXACT)
    assert not steps[2][1].feasible  # the third stride is 0.24 m sideways: beyond the area
    third = mirrored_in_support(steps[2][1].stance, steps[2][1].swing)
    assert third.y > scenario.params.landing_area.y[1]


def test_fig11_nishiwaki_leaves_an_error_while_the_target_is_held():
    scenario, steps = run("fig11", "nishiwaki", unbounded=True, steps=30)
    target = scenario.targets[-1]
    errors = [math.hypot(m.com.x - target.x, m.com.y - target.y) for _, m in steps]
    assert errors[3] > 0.04  # at i = 4, where the paper's figure ends
    # held for 26 more steps, the COM still swings 1 cm off the target every other step
    assert all(max(a, b) > 9e-3 for a, b in zip(errors[3:], errors[4:], strict=False))


def test_fig13_proposed_method_tracks_three_target_updates_and_never_leaves_the_area():
    scenario, steps = run("fig13", "self-consistent")
    reached = first_canonical_step(scenario, steps)
    # The paper reached the last target at i = 13 with an area it does not give; ours: 14.
    assert reached == 14
    assert all(m.feasible for _, m in steps)
    assert not any(m.escape for _, m in steps)
    for _, m in steps:
        if m.swing is not None:
            assert scenario.params.landing_area.contains(
                mirrored_in_support(m.stance, m.swing), 1e-9
            )
