"""The hot path's contract pieces: the decimated robot view (`railstep/robot/view`), derived
the same way by the robot and by a replay of an old recording, and the robot's count of
ticks that executed a fresh command (answering a state at most one tick old)."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from operator_cli.log_tools.replay_core import Item, select, with_robot_view
from robot_sim.kinematic_backend import KinematicBackend
from robot_sim.kinematics import standing_joint_angles
from schemas import (
    HEARTBEAT_KEY,
    ROBOT_STATE_KEY,
    ROBOT_VIEW_KEY,
    ROBOT_VIEW_MAX_PERIOD_S,
    ROBOT_VIEW_PERIOD_S,
    ROBOT_VIEW_RATE_HZ,
    encode,
    model_for_key,
)
from schemas.rates import robot_view_period_s
from services.common.decimate import ViewDecimator
from services.robot.core import TICK_S, RobotCore
from services.robot.messages import joint_command_message
from tests.test_recorder import robot_state


def tick_times(ticks: int, start: float = 0.0) -> list[float]:
    """Robot times of consecutive 5 ms ticks, summed as the backend sums them."""
    times, t = [], start
    for _ in range(ticks):
        t += TICK_S
        times.append(t)
    return times


def test_the_view_is_a_robot_state_at_its_rate():
    assert model_for_key(ROBOT_VIEW_KEY) is model_for_key(ROBOT_STATE_KEY)
    assert 30 <= ROBOT_VIEW_RATE_HZ <= 50


def test_one_state_in_five_at_200_hz_evenly_spaced():
    view = ViewDecimator()
    chosen = [t for t in tick_times(2000) if view.due(t)]
    # 5 ms .. 10 s: the first state, then one at each period boundary up to 10 s
    assert len(chosen) == 1 + round(2000 * TICK_S * ROBOT_VIEW_RATE_HZ)
    gaps = {round(b - a, 9) for a, b in zip(chosen[1:], chosen[2:], strict=False)}
    assert gaps == {round(ROBOT_VIEW_PERIOD_S, 9)}


@given(st.lists(st.floats(0.0, 100.0), min_size=1, max_size=200))
def test_never_two_states_in_one_period_of_increasing_time(times):
    view = ViewDecimator()
    chosen = [t for t in sorted(times) if view.due(t)]
    assert chosen[0] == min(times)  # the first state is always in the view
    buckets = [int(t / ROBOT_VIEW_PERIOD_S + 1e-6) for t in chosen]
    assert len(buckets) == len(set(buckets))


@pytest.mark.parametrize(
    ("speed", "period_s"),
    [(0.0, 0.025), (0.5, 0.025), (1.0, 0.025), (2.0, 0.05), (5.0, 0.125), (10.0, 0.25),
     (40.0, 0.25)],
)  # fmt: skip
def test_a_robot_paced_faster_than_real_time_keeps_the_view_at_its_rate_of_wall_time(
    speed, period_s
):
    # unpaced (0) and real time or slower: the robot-time rule; faster: 40 Hz of wall time,
    # up to the longest period
    assert robot_view_period_s(speed) == pytest.approx(period_s)
    assert robot_view_period_s(speed) <= ROBOT_VIEW_MAX_PERIOD_S
    wall_hz = 1.0 / (robot_view_period_s(speed) / max(speed, 1e-9))
    if 1.0 <= speed <= 10.0:
        assert wall_hz == pytest.approx(ROBOT_VIEW_RATE_HZ)


def test_at_5x_one_state_in_twenty_five_is_in_the_view():
    view = ViewDecimator(robot_view_period_s(5.0))
    chosen = [t for t in tick_times(2000) if view.due(t)]
    assert len(chosen) == 1 + 2000 // 25
    assert {round(b - a, 9) for a, b in zip(chosen[1:], chosen[2:], strict=False)} == {0.125}


@pytest.mark.parametrize("speed", [-1.0, float("inf"), float("nan")])
def test_a_bad_speed_has_no_view_period(speed):
    with pytest.raises(ValueError, match="speed"):
        robot_view_period_s(speed)


def test_time_going_back_restarts_the_view():
    view = ViewDecimator()
    assert view.due(5.0) and not view.due(5.005)
    assert view.due(0.005)  # a robot reset


def test_bad_period_is_refused():
    with pytest.raises(ValueError, match="period_s"):
        ViewDecimator(0.0)


def test_an_old_recording_gets_the_view_the_robot_would_have_published():
    times = tick_times(100)
    states = [
        Item(ROBOT_STATE_KEY, encode(robot_state(k, t)), 10**9 + k) for k, t in enumerate(times)
    ]
    beat = Item(HEARTBEAT_KEY, b"{}", 10**9)
    replayed = with_robot_view([beat, *states])
    view = [item for item in replayed if item.topic == ROBOT_VIEW_KEY]
    decimator = ViewDecimator()
    due = [item for item, t in zip(states, times, strict=True) if decimator.due(t)]
    assert [(v.data, v.time_ns) for v in view] == [(s.data, s.time_ns) for s in due]
    assert len(view) == 1 + 100 * TICK_S * ROBOT_VIEW_RATE_HZ
    # each view right after the state it repeats; nothing else changed
    assert [i for i in replayed if i.topic != ROBOT_VIEW_KEY] == [beat, *states]
    position = {id(i): n for n, i in enumerate(replayed)}
    assert all(replayed[position[id(v)] - 1].data == v.data for v in view)
    assert {i.topic for i in select(replayed, topics=[ROBOT_VIEW_KEY]).items} == {ROBOT_VIEW_KEY}


def test_a_new_recording_is_replayed_as_recorded():
    state = encode(robot_state(1, 0.005))
    recorded = [Item(ROBOT_STATE_KEY, state, 1), Item(ROBOT_VIEW_KEY, state, 1)] + [
        Item(ROBOT_STATE_KEY, encode(robot_state(k, 0.005 * k)), k) for k in range(2, 20)
    ]
    assert with_robot_view(recorded) == recorded


def test_fresh_counts_commands_answering_a_state_at_most_one_tick_old():
    core = RobotCore(KinematicBackend())
    q = standing_joint_angles()
    core.tick(None)  # standing before any command: not a commanded tick
    assert (core.counters.commanded, core.counters.fresh) == (0, 0)
    core.tick(joint_command_message(core.t, q, 0))  # lockstep: answers the latest state
    core.tick(joint_command_message(core.t - TICK_S, q, 1))  # one tick of lag
    core.tick(None)  # the same command again: now two ticks old
    core.tick(joint_command_message(core.t - 3 * TICK_S, q, 2))  # three ticks old
    assert (core.counters.commanded, core.counters.fresh) == (4, 2)
    assert core.counters.fresh_share == pytest.approx(0.5)
