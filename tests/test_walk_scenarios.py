"""Section IV's scenarios walked in PyBullet (DIRECT) with the robot's own landing area, and
the walks the issue adds: long straight, sideways both ways, 180 deg in place, backwards.

Each: no fall; every landing within 5 mm and 2 deg of its milestone relative to the measured
support foot; the final stance within 1.5 cm and 3 deg of the canonical stance of the last
target in the world; never a tick without ground contact.
"""

from __future__ import annotations

import math

import pytest

from planar import Pose2, Stance, canonical_stance
from robot_sim.registry import make_backend
from services.navigator.paper import paper_scenario
from services.navigator.robot_params import robot_navigator_params
from services.navigator.scenario import PlannedScenario
from services.simulation.run import simulate

ROBOT = robot_navigator_params()
HOME = canonical_stance(Pose2(0.0, 0.0, 0.0), ROBOT.p_fc, ROBOT.theta_fb)


def paper_walk(name: str) -> PlannedScenario:
    """The paper's targets from the paper's initial COM, on the robot's p_FC and area."""
    initial = HOME
    if name == "fig9_lower":  # the staggered start: feet 10 cm apart along x
        initial = Stance(Pose2(-0.05, ROBOT.p_fc[1], 0.0), Pose2(0.05, -ROBOT.p_fc[1], 0.0))
    return PlannedScenario(ROBOT, initial, paper_scenario(name).targets, 60)


def walk_to(x: float, y: float, theta: float) -> PlannedScenario:
    return PlannedScenario(ROBOT, HOME, (Pose2(x, y, theta),), 80)


WALKS = {
    "fig11": paper_walk("fig11"),
    "fig9_upper_pivot_turn": paper_walk("fig9_upper"),
    "fig9_lower_pivot_turn": paper_walk("fig9_lower"),
    "fig13_three_target_updates": paper_walk("fig13"),
    "straight_20_steps": walk_to(1.6, 0.0, 0.0),
    "sideways_left": walk_to(0.0, 0.4, 0.0),
    "sideways_right": walk_to(0.0, -0.4, 0.0),
    "turn_180_in_place": walk_to(0.0, 0.0, math.pi),
    "backwards": walk_to(-0.4, 0.0, 0.0),
}


@pytest.fixture(scope="module")
def summaries():
    done = {}

    def run(name: str) -> dict:
        if name not in done:
            backend = make_backend("pybullet")
            try:
                done[name] = simulate(WALKS[name], backend)
            finally:
                backend.close()
        return done[name]

    return run


@pytest.mark.parametrize("name", sorted(WALKS))
def test_the_walk_stays_up_and_lands_every_step_where_planned(name, summaries):
    s = summaries(name)
    assert s["falls"] == 0
    assert s["ticks_without_contact"] == 0
    assert s["steps"] >= 2
    assert s["touchdown_error_step_mm"] <= 5.0
    assert s["touchdown_error_step_deg"] <= 2.0


@pytest.mark.parametrize("name", sorted(WALKS))
def test_the_walk_ends_in_the_canonical_stance_of_the_last_target(name, summaries):
    s = summaries(name)
    assert s["final_stance_error_mm"] <= 15.0
    assert s["final_stance_error_deg"] <= 3.0


def test_the_straight_walk_takes_at_least_20_steps(summaries):
    assert summaries("straight_20_steps")["steps"] >= 20
