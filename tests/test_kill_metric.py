"""The kill test's "walking on" measure (tests/kill_measure.walking_on) on made-up tracks
of a walk: its gait's pauses are no stall wherever they fall; a stall, a robot restart and views
that stopped coming are counted from the kill."""

from __future__ import annotations

import pytest

from tests.kill_measure import walking_on

GOAL = (1.0, 0.0, 0.0)
KILL = 10.05  # wall s: between two views


def walk(pieces: list[tuple[int, float]]) -> list[tuple[float, float, float, float]]:
    """A track along x towards GOAL from x = 0, a view every 0.1 s of wall from 9 s and 0.2
    robot s from 50 s: each piece is (views, m moved per view); 0 stands."""
    track, x = [], 0.0
    for views, step in pieces:
        for _ in range(views):
            i = len(track)
            track.append((9.0 + 0.1 * i, 50.0 + 0.2 * i, x, 0.0))
            x += step
    return track


def test_a_walk_that_never_stopped_walks_on_at_its_first_progress_after_the_kill():
    # 2 cm in 2 views (0.4 robot s), and a pause of 2 views late in the walk (0.8 robot s)
    track = walk([(20, 0.0125), (2, 0.0), (60, 0.0125)])
    resumed, longest, _ = walking_on(track, GOAL, KILL, end_m=0.0)
    assert resumed == pytest.approx(10.2)  # 2 views after the last one before the kill
    assert longest == pytest.approx(0.8)


def test_a_stall_after_the_kill_walks_on_when_it_ends():
    # stands from the view at the kill (x = 0.125) for 12 views, then walks on
    track = walk([(10, 0.0125), (11, 0.0), (60, 0.0125)])
    resumed, longest, at_m = walking_on(track, GOAL, KILL, end_m=0.0)
    assert resumed == pytest.approx(11.3)
    assert longest == pytest.approx(2.6)
    assert at_m == pytest.approx(0.875)


def test_views_that_stopped_coming_count_from_the_kill():
    # the robot walked on, but nothing of it was seen for 2 s of wall (a router restarting)
    seen = [v for v in walk([(80, 0.0125)]) if not KILL <= v[0] < KILL + 2.0]
    resumed, _, _ = walking_on(seen, GOAL, KILL, end_m=0.0)
    assert resumed == pytest.approx(12.1)


def test_a_robot_restart_is_a_stall_whatever_its_clock_says():
    # the successor's clock starts at 0, it stands 3 views, then walks on
    before = walk([(11, 0.0125)])
    x = before[-1][2]
    stands = [(KILL + 0.1 * i, 0.2 * i, x, 0.0) for i in range(1, 4)]
    walks = [(KILL + 0.3 + 0.1 * i, 0.6 + 0.2 * i, x + 0.0125 * i, 0.0) for i in range(1, 40)]
    resumed, longest, _ = walking_on(before + stands + walks, GOAL, KILL, end_m=0.0)
    assert longest == float("inf")
    assert resumed == pytest.approx(KILL + 0.5)


def test_the_last_small_steps_near_the_goal_are_no_stall():
    # within 6.25 cm it creeps 0.5 mm per view to 3 cm of the goal, where it stops
    track = walk([(76, 0.0125), (40, 0.0005)])
    resumed, _, _ = walking_on(track, GOAL, KILL, end_m=0.0305)
    assert resumed == pytest.approx(10.2)
