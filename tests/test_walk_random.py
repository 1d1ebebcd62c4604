"""Random target sequences from the navigator's property generator, walked in PyBullet with
the robot's own landing area: 0 falls (5 in `make test`, 200 behind the slow marker)."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings

from planar import Pose2, canonical_stance
from robot_sim.registry import make_backend
from services.navigator.bounds import steps_bound
from services.navigator.robot_params import robot_navigator_params
from services.navigator.scenario import PlannedScenario
from services.simulation.run import simulate
from tests.navigator_strategies import target_sequences

ROBOT = robot_navigator_params()
HOME = canonical_stance(Pose2(0.0, 0.0, 0.0), ROBOT.p_fc, ROBOT.theta_fb)
HELD_STEPS = 6  # each target but the last is held this long (3 s), then replaced


def walks(count: int) -> settings:
    # derandomized: the same walks in every run, so a failure names its target sequence
    return settings(
        max_examples=count,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=list(HealthCheck),
    )


def walk(targets: list[Pose2]) -> dict:
    per_step = [t for t in targets[:-1] for _ in range(HELD_STEPS)] + [targets[-1]]
    steps = len(per_step) + steps_bound(ROBOT, HOME, targets[-1]) + 10
    backend = make_backend("pybullet")
    try:
        return simulate(
            PlannedScenario(ROBOT, HOME, tuple(per_step), steps),
            backend,
            max_time=0.5 * steps + 5.0,
        )
    finally:
        backend.close()


def check(summary: dict) -> None:
    assert summary["falls"] == 0, summary
    assert summary["ticks_without_contact"] == 0, summary


@walks(5)
@given(target_sequences(Pose2(0.0, 0.0, 0.0)))
def test_random_target_sequences_are_walked_without_a_fall(targets):
    check(walk(targets))


@pytest.mark.slow
@walks(200)
@given(target_sequences(Pose2(0.0, 0.0, 0.0)))
def test_random_target_sequences_soak(targets):
    check(walk(targets))
