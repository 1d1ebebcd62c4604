"""A navigator that (re)starts is told by the api the goal the walk was going to, so a crash
of the navigator costs a pause, not the operator's command (real uvicorn, InMemoryBus)."""

from collections.abc import Iterator

import pytest

from schemas import (
    HEARTBEAT_KEY,
    HEARTBEAT_TIMEOUT_S,
    MILESTONE_KEY,
    STOP_KEY,
    TARGET_KEY,
    Heartbeat,
    StopCommand,
    Target,
)
from tests.test_api import Api, milestone, running_api, wait_until


@pytest.fixture
def api() -> Iterator[Api]:
    with running_api() as running:
        yield running


def navigator_restarts(api: Api) -> None:
    api.monotonic.now += 1.0
    api.bus.declare_liveliness("navigator")


def test_a_new_navigator_is_told_the_goal_of_the_last_milestone(api):
    api.bus.publish(MILESTONE_KEY, milestone())  # the old navigator steering to (1, 0, 0)
    navigator_restarts(api)
    assert wait_until(lambda: api.inbox.of(Target))
    [resumed] = api.inbox.of(Target)
    assert (resumed.x, resumed.y, resumed.theta, resumed.frame) == (1.0, 0.0, 0.0, "world")
    assert api.client.get("/state").json()["target"]["x"] == 1.0


def test_a_target_the_old_navigator_never_answered_is_sent_again(api):
    api.bus.publish(MILESTONE_KEY, milestone())
    api.monotonic.now += 1.0
    assert api.post("/target", {"x": 2.0, "y": -1.0, "theta": 0.5}).status_code == 202
    navigator_restarts(api)
    assert wait_until(lambda: len(api.inbox.of(Target)) == 2)
    posted, resumed = api.inbox.of(Target)
    assert (resumed.x, resumed.y, resumed.theta) == (posted.x, posted.y, posted.theta)
    assert resumed.t >= posted.t


def test_a_stop_after_the_last_milestone_is_sent_again_not_the_old_goal(api):
    api.bus.publish(MILESTONE_KEY, milestone())
    api.monotonic.now += 1.0
    assert api.post("/stop").status_code == 202
    navigator_restarts(api)
    assert wait_until(lambda: len(api.inbox.of(StopCommand)) == 2)
    assert api.inbox.of(Target) == []
    assert api.client.get("/state").json()["target"] is None


def test_a_stop_by_another_sender_counts_too(api):
    api.post("/target", {"x": 2.0, "y": 0.0})
    api.monotonic.now += 1.0
    api.bus.publish(STOP_KEY, StopCommand(t=1.0, source="operator"))
    navigator_restarts(api)
    assert wait_until(lambda: len(api.inbox.of(StopCommand)) == 2)
    assert len(api.inbox.of(Target)) == 1  # only the posted one


def test_an_operator_target_after_the_milestone_is_the_one_resumed(api):
    api.bus.publish(MILESTONE_KEY, milestone())
    api.monotonic.now += 1.0
    api.bus.publish(TARGET_KEY, Target(t=1.0, x=-1.0, y=0.5, source="operator"))
    navigator_restarts(api)
    assert wait_until(lambda: len(api.inbox.of(Target)) == 2)
    assert (api.inbox.of(Target)[-1].x, api.inbox.of(Target)[-1].y) == (-1.0, 0.5)


def test_a_navigator_appearing_before_anything_was_heard_is_told_nothing(api):
    navigator_restarts(api)
    api.bus.declare_liveliness("robot")
    assert wait_until(lambda: api.client.get("/state").json()["services"]["robot"])
    assert api.inbox.messages == []


def beat(api: Api, seq: int) -> None:
    api.bus.publish(HEARTBEAT_KEY, Heartbeat(t=float(seq), source="keyboard", seq=seq))


def test_heartbeats_that_stopped_while_no_navigator_was_there_mean_stop(api):
    """The old navigator's dead-man would have fired: the new one is told to stop, not to
    walk on to the goal of an operator who is gone."""
    api.bus.publish(MILESTONE_KEY, milestone())
    api.monotonic.now += 0.1
    beat(api, 1)
    api.monotonic.now += HEARTBEAT_TIMEOUT_S + 0.5  # silent past the timeout
    navigator_restarts(api)
    assert wait_until(lambda: api.inbox.of(StopCommand))
    [stop] = api.inbox.of(StopCommand)
    assert "heartbeats" in stop.reason
    assert api.inbox.of(Target) == []


def test_an_operator_still_beating_gets_its_walk_resumed(api):
    api.bus.publish(MILESTONE_KEY, milestone())
    api.monotonic.now += 0.1
    beat(api, 1)
    api.monotonic.now += HEARTBEAT_TIMEOUT_S / 2
    api.bus.declare_liveliness("navigator")
    assert wait_until(lambda: api.inbox.of(Target))
    assert api.inbox.of(StopCommand) == []


def test_a_target_after_the_dead_man_fired_is_resumed_as_the_dead_man_fires_once(api):
    beat(api, 1)
    api.monotonic.now += HEARTBEAT_TIMEOUT_S + 1.0  # the dead-man fired: disarmed
    assert api.post("/target", {"x": 0.5, "y": 0.5}).status_code == 202
    navigator_restarts(api)
    assert wait_until(lambda: len(api.inbox.of(Target)) == 2)
    assert api.inbox.of(StopCommand) == []
