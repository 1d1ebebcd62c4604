"""A robot standing after a turned walk stays where it stands (issue 17): the service cores in
lockstep on PyBullet DIRECT walk to a robot-frame target, then stand with no target change.
Goal: sole yaw drift < 0.05 deg/min and position drift < 0.2 mm/min, no step taken.

Before the feet had friction anchors, the same runs crept 0.5-4.7 deg/min and 0.8-5.6 mm/min
(worst 10 s window of the first minute; bench/bench_standing_drift.py)."""

from __future__ import annotations

import pytest

pytest.importorskip("robot_sim.pybullet_backend")

from bench.bench_standing_drift import WALKS, StandingDrift, standing_drift  # noqa: E402

YAW_GOAL = 0.05  # deg/min
POSITION_GOAL = 0.2  # mm/min


def check(d: StandingDrift) -> None:
    assert not d.fallen
    assert d.steps_while_standing == 0, d
    assert d.yaw_rate < YAW_GOAL, d
    assert d.position_rate < POSITION_GOAL, d


@pytest.mark.parametrize("walk", ["-50 deg", "+69 deg"])
def test_standing_after_a_turned_walk_neither_turns_nor_creeps(walk: str) -> None:
    """40 s of standing, rates over 20 s windows."""
    check(standing_drift(*WALKS[walk], minutes=40 / 60, window=20.0))


@pytest.mark.slow
@pytest.mark.parametrize("walk", list(WALKS))
def test_ten_minutes_of_standing_at_any_heading(walk: str) -> None:
    """10 minutes of standing, rates over 1-minute windows."""
    check(standing_drift(*WALKS[walk], minutes=10.0, window=60.0))
