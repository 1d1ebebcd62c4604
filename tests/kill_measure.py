"""How the kill test (tests/test_failsafe_kills.py) tells when a walk walks on after a kill,
from what a client saw of the robot: pure, so tests/test_kill_metric.py checks it on made-up
tracks."""

from __future__ import annotations

import math

PROGRESS_M = 0.02  # closer to the goal by this: the walk has resumed
ARRIVED_M = 0.05  # within this of the goal: arrived
# robot s: a walk at its gait gets PROGRESS_M closer within this; its longest such wait was
# 0.30-0.50 robot s over 12 walks of 1 m at 5x without kills (2026-12-17)
GAIT_PAUSE_S = 1.0


def walking_on(
    track: list[tuple[float, float, float, float]],
    goal: tuple[float, float, float],
    after: float,
    end_m: float,
) -> tuple[float, float, float]:
    """When the walk to ``goal`` seen as ``track`` (wall s, robot s, x, y per view of the robot)
    was walking again after wall ``after`` (the kill): the later of its first view PROGRESS_M
    closer to the goal than the last view before ``after`` (so views that stopped coming
    count) and the end of its last stall, a view that waited longer than GAIT_PAUSE_S of robot
    time (or across a robot restart, whose clock starts again) for one PROGRESS_M closer.
    Views within PROGRESS_M of ARRIVED_M (or of ``end_m``, where the walk ended) of the goal
    are its last small steps, no stall.

    Returns (wall s, the longest such wait in robot s, how far from the goal it began, m).
    """
    views = [(w, t, math.hypot(x - goal[0], y - goal[1])) for w, t, x, y in track]
    before = [v for v in views if v[0] < after]
    views = [v for v in views if v[0] >= after]
    if before:  # the kill instant, as the robot was last seen before it
        views.insert(0, (after, before[-1][1], before[-1][2]))
    final_m = max(end_m, ARRIVED_M) + PROGRESS_M
    resumed = next((w for w, _, d in views[1:] if d <= views[0][2] - PROGRESS_M), after)
    longest, at_m = 0.0, math.nan
    for i, (_, t, d) in enumerate(views):
        if d <= final_m:
            break
        later = next(((w, u) for w, u, e in views[i + 1 :] if e <= d - PROGRESS_M), None)
        if later is None:
            continue
        wait = later[1] - t if later[1] >= t else math.inf
        if wait > longest:
            longest, at_m = wait, d
        if wait > GAIT_PAUSE_S:
            resumed = max(resumed, later[0])
    return resumed, longest, at_m
