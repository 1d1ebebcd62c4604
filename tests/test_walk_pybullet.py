"""The walking loop on the real PyBullet robot (DIRECT): hand-made plans and the navigator.

Each walk: no fall, every touchdown within 5 mm and 2 deg of its milestone (landing foot in
the measured support foot's frame), never a tick without ground contact, and the final stance
within 1.5 cm and 3 deg of the last milestone.
"""

from __future__ import annotations

import math

import pytest

from planar import Pose2, Stance, compose
from planar import relative_pose as relative
from services.pattern_generator.footstep import Footstep
from services.simulation import plans
from services.simulation.walk import (
    WalkResult,
    footstep_source,
    measured_stance,
    navigator_source,
    walk,
)

pybullet_backend = pytest.importorskip("robot_sim.pybullet_backend")

START = plans.canonical(Pose2(0.0, 0.0, 0.0))


def _pivots() -> list[Footstep]:
    """A right turn on the right foot, then back left on the left foot."""
    first = plans.pivot_turn(START, -math.pi / 2, 3, "right")
    return first + plans.pivot_turn(first[-1].stance, math.pi / 2, 3, "left")


def _random_landing_area_steps(seed: int, n: int = 12) -> list[Footstep]:
    """Alternating steps drawn uniformly from the robot's landing area (its extremes included),
    skipping draws whose soles would overlap."""
    import random

    from robot_sim import model

    area = model.robot_landing_area()
    rng = random.Random(seed)
    feet = {"left": START.left, "right": START.right}
    side = "left"
    steps: list[Footstep] = []
    while len(steps) < n:
        x, y, th = (rng.uniform(*area[k]) for k in ("x", "y", "theta"))
        if model.soles_overlap(x, y, th):
            continue
        support = feet["right" if side == "left" else "left"]
        sign = 1.0 if side == "left" else -1.0
        feet[side] = compose(support, (x, sign * y, sign * th))
        steps.append(Footstep(side, feet["left"], feet["right"]))  # type: ignore[arg-type]
        side = "right" if side == "left" else "left"
    return steps


PLANS = {
    "straight_20": plans.straight(START, 20, 0.05),
    "sideways_left": plans.sideways(START, 4, 0.03),
    "sideways_right": plans.sideways(START, 4, -0.03),
    "turn_180_in_place": plans.turn_in_place(START, math.pi, 0.3),
    "backwards": plans.straight(START, 10, -0.04),
    "pivot_turns": _pivots(),
    "random_landing_area": _random_landing_area_steps(6),
}


def run_walk(source, start=START) -> WalkResult:
    backend = pybullet_backend.PyBulletBackend()
    try:
        return walk(backend, source, start=start, max_time=40.0)
    finally:
        backend.close()


def check_walk(result: WalkResult, steps: list[Footstep]) -> None:
    assert not result.fallen
    assert result.ik_failures == 0
    assert len(result.touchdowns) == len(steps)
    for td in result.touchdowns:
        assert td.position_error <= 0.005, td
        assert abs(td.error[2]) <= math.radians(2.0), td
    assert all(r.obs.contacts.left or r.obs.contacts.right for r in result.records)
    final = measured_stance(result.final)
    last = steps[-1]
    for side in ("left", "right"):
        err = relative(final.foot(side), last.foot(side))
        assert math.hypot(err.x, err.y) <= 0.015, (side, err)
        assert abs(err.theta) <= math.radians(3.0), (side, err)


@pytest.mark.parametrize("name", list(PLANS))
def test_hand_made_walks_stay_up_and_land_on_their_milestones(name: str) -> None:
    steps = PLANS[name]
    check_walk(run_walk(footstep_source(steps)), steps)


def test_navigator_walk_reaches_its_target() -> None:
    from robot_sim import model
    from services.navigator.params import FootShape, LandingArea, NavigatorParams
    from services.navigator.planner import Navigator

    params = NavigatorParams(
        p_fc=model.ROBOT_P_FC,
        landing_area=LandingArea(**model.robot_landing_area()),
        foot=FootShape(model.FOOT_LENGTH, model.FOOT_WIDTH),
    )
    nav = Navigator(params)
    target = Pose2(0.3, 0.1, 0.6)
    nav.set_target(target)
    result = run_walk(navigator_source(nav))
    assert result.footsteps, "the navigator gave no step"
    check_walk(result, result.footsteps)
    body = plans.body_of(measured_stance(result.final))
    assert math.hypot(body.x - target.x, body.y - target.y) <= 0.015
    assert abs(body.theta - target.theta) <= math.radians(3.0)


@pytest.mark.slow
def test_closed_loop_holds_the_world_target_better_than_open_loop() -> None:
    """62 steps (30 ahead, 180 deg in place, 10 ahead): re-anchoring keeps the final stance on
    the world milestone; the open loop of Kajita 2003 drifts (measured: 6.9 mm vs 0.4 mm)."""
    ahead = plans.straight(START, 29, 0.06)
    turn = plans.turn_in_place(ahead[-1].stance, math.pi, 0.3)
    steps = ahead + turn + plans.straight(turn[-1].stance, 9, 0.06)
    errors = {}
    for closed in (True, False):
        backend = pybullet_backend.PyBulletBackend()
        try:
            result = walk(backend, footstep_source(steps), start=START, max_time=100.0,
                          closed_loop=closed)  # fmt: skip
        finally:
            backend.close()
        assert not result.fallen
        final = measured_stance(result.final)
        errors[closed] = max(
            math.hypot(*relative(final.foot(s), steps[-1].foot(s))[:2]) for s in ("left", "right")
        )
    assert errors[True] <= 0.002
    assert errors[True] < errors[False] / 3


def test_the_service_cores_walk_the_pybullet_robot_to_a_target() -> None:
    """Robot core + pattern generator node + navigator node in lockstep, as over Zenoh."""
    from schemas import Target
    from services.pattern_generator.node import stance_of
    from tests.test_pattern_node import run_stack

    backend = pybullet_backend.PyBulletBackend()
    try:
        core, pgn, _, states = run_stack(
            Target(t=0.0, x=0.3, y=-0.2, theta=-0.7, source="t"), backend
        )
    finally:
        backend.close()
    assert not any(s.fallen for s in states)
    assert all(s.contacts.left or s.contacts.right for s in states)
    body = plans.body_of(stance_of(states[-1]))
    assert math.hypot(body.x - 0.3, body.y + 0.2) <= 0.015
    assert abs(body.theta + 0.7) <= math.radians(3.0)
    assert core.counters.holds == 0


def steer_randomly(seed: int, every: tuple[float, float], seconds: float = 40.0):  # type: ignore[no-untyped-def]
    """The service cores in lockstep while an 'operator' sends a random robot-frame target
    every `every` s (uniform): the navigator re-answers, the generator takes what it can."""
    import random

    from schemas import Target
    from tests.lockstep import Lockstep

    rng = random.Random(seed)
    backend = pybullet_backend.PyBulletBackend()
    try:
        stack = Lockstep(backend)
        state, wait = stack.tick(), rng.uniform(*every)
        while stack.t < seconds and not state.fallen:
            state = stack.run(min(wait, seconds - stack.t))
            wait = rng.uniform(*every)
            target = Target(
                t=stack.t, x=rng.uniform(-0.3, 0.5), y=rng.uniform(-0.3, 0.3),
                theta=rng.uniform(-1.5, 1.5), frame="robot", source="test",
            )  # fmt: skip
            stack.send_target(target)
        return state, stack.pgn
    finally:
        backend.close()


def test_random_steering_every_one_to_four_seconds_stays_up() -> None:
    state, pgn = steer_randomly(seed=1, every=(1.0, 4.0))
    assert not state.fallen, f"fell at {state.t:.2f} s"
    assert pgn.pg is not None and pgn.pg.steps_started > 50


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(8))
def test_random_steering_soak(seed: int) -> None:
    state, _ = steer_randomly(seed=seed, every=(1.0, 4.0))
    assert not state.fallen, f"fell at {state.t:.2f} s"


# The last steps before the hour soak's fall (2026-12-17, lockstep, every command on time, fell
# at 3202.45 s of robot time), world poses as the milestones gave them: a walk turning left,
# then the target swung right and the same foot swung twice. Walked from the stance before them.
SOAK_FALL_START = Stance(Pose2(0.0666, 0.2687, 0.3787), Pose2(0.1036, 0.1973, 0.3913))
SOAK_FALL_STEPS = [
    ("left", (0.1077, 0.3558, 0.4704)),
    ("right", (0.1522, 0.2887, 0.4827)),
    ("left", (0.1542, 0.4534, 0.5726)),
    ("right", (0.2074, 0.3926, 0.5865)),
    ("left", (0.2030, 0.5546, 0.6786)),
    ("left", (0.1609, 0.5173, 0.3365)),  # the same foot again: toe-in at the area's -0.25 rad
    ("right", (0.1414, 0.4155, 0.0111)),
    ("left", (0.1835, 0.5169, -0.2389)),
]


def _soak_fall_plan() -> list[Footstep]:
    feet = {"left": SOAK_FALL_START.left, "right": SOAK_FALL_START.right}
    steps = []
    for side, pose in SOAK_FALL_STEPS:
        feet[side] = Pose2(*pose)
        steps.append(Footstep(side, feet["left"], feet["right"]))  # type: ignore[arg-type]
    return steps


def test_the_hour_soaks_last_steps_same_foot_twice_after_a_turn_stay_up() -> None:
    """The hour soak's fall (issue 16): the 5th step lands the left sole 13.7 cm beside and
    8.6 cm ahead of the right, and the 6th swings the left again. Taken directly, the ZMP never
    left the right foot, the COM stayed over it, the left target went beyond the leg's reach
    60 ms before touchdown (the whole-body IK failed, the command froze), the sole stayed 2 cm
    up and the robot pirouetted on its right foot (-0.6 rad in 0.5 s) and fell. The same foot
    twice is now deferred: the robot stops on both feet first."""
    steps = _soak_fall_plan()
    result = run_walk(footstep_source(steps), start=SOAK_FALL_START)
    check_walk(result, steps)
    assert result.deferred == 1  # the left's second swing, after a stop
