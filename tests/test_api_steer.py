"""POST /steer and /ws/steer against a real uvicorn server on loopback, over an InMemoryBus."""

from __future__ import annotations

import json
import socket

import pytest
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from planar import Pose2, compose
from schemas import (
    PLAN_KEY,
    ROBOT_VIEW_KEY,
    STEER_KEY,
    STOP_KEY,
    Contacts,
    RobotState,
    Steer,
    StepRequest,
    StopCommand,
)
from services.api.settings import DEFAULT_STEER_RATE
from services.navigator.node import NavigatorNode
from services.navigator.robot_params import robot_navigator_params
from tests.api_harness import Api, running_api
from tests.waiting import wait_until


@pytest.fixture
def api():
    with running_api() as running:
        running.bus.subscribe(STEER_KEY, running.inbox)
        yield running


BAD_STICKS = [
    pytest.param({"x": 1.5, "y": 0, "yaw": 0}, "x", id="x-over-one"),
    pytest.param({"x": 0, "y": -1.01, "yaw": 0}, "y", id="y-under-minus-one"),
    pytest.param({"x": 0, "y": 0, "yaw": "0.5"}, "yaw", id="string"),
    pytest.param({"x": 0, "y": 0, "yaw": True}, "yaw", id="bool"),
    pytest.param({"x": 0, "y": 0}, "yaw", id="missing-axis"),
    pytest.param({"x": 0, "y": 0, "yaw": 0, "speed": 1}, "speed", id="extra-field"),
]


def ws_url(api: Api) -> str:
    return api.url.replace("http://", "ws://") + "/ws/steer"


def test_a_stick_is_accepted_and_published(api):
    response = api.post("/steer", {"x": 1.0, "y": -0.5, "yaw": 0.25})
    assert response.status_code == 202, response.text
    body = response.json()
    [published] = api.inbox.of(Steer)
    assert (published.x, published.y, published.yaw, published.source) == (1.0, -0.5, 0.25, "api")
    assert body["t"] == published.t and body["x"] == 1.0


def test_a_stick_drops_the_pose_target_from_state(api):
    api.post("/target", {"x": 1, "y": 1})
    api.post("/steer", {"x": 0, "y": 0, "yaw": 0})  # centred: nothing overridden
    assert api.client.get("/state").json()["target"] is not None
    api.post("/steer", {"x": 0.2, "y": 0, "yaw": 0})
    assert api.client.get("/state").json()["target"] is None


@pytest.mark.parametrize(("stick", "field"), BAD_STICKS)
def test_bad_sticks_are_422_naming_the_axis(api, stick, field):
    response = api.post("/steer", stick)
    assert response.status_code == 422, response.text
    assert field in response.json()["message"]
    assert api.inbox.of(Steer) == []


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity", "1e400"])
def test_non_finite_axes_are_422(api, literal):
    body = f'{{"x": {literal}, "y": 0, "yaw": 0}}'
    response = api.client.post("/steer", content=body, headers={"content-type": "application/json"})
    assert response.status_code == 422, response.text
    assert api.inbox.of(Steer) == []


def test_steering_needs_the_token_when_one_is_set():
    with running_api(api_token="a-long-enough-secret-token") as api:
        api.bus.subscribe(STEER_KEY, api.inbox)
        assert api.post("/steer", {"x": 1, "y": 0, "yaw": 0}).status_code == 401
        headers = {"authorization": "Bearer a-long-enough-secret-token"}
        assert api.post("/steer", {"x": 1, "y": 0, "yaw": 0}, headers=headers).status_code == 202
        with pytest.raises(InvalidStatus, match="403"):  # refused at the handshake
            connect(ws_url(api), open_timeout=5)
        with connect(ws_url(api), additional_headers=headers, open_timeout=5) as ws:
            ws.send(json.dumps({"x": 0.5, "y": 0, "yaw": 0}))
            assert wait_until(lambda: len(api.inbox.of(Steer)) == 2)


def test_a_stream_over_the_rate_is_429_not_queued(api):
    burst = DEFAULT_STEER_RATE.burst  # the test clock stands still: no refill
    codes = [api.post("/steer", {"x": 0.1, "y": 0, "yaw": 0}).status_code for _ in range(burst + 3)]
    assert codes[:burst] == [202] * burst and set(codes[burst:]) == {429}
    assert len(api.inbox.of(Steer)) == burst


def test_the_websocket_publishes_frames_and_stops_when_closed(api):
    with connect(ws_url(api), open_timeout=5) as ws:
        for k in range(5):
            ws.send(json.dumps({"x": 0.2 * k, "y": 0.0, "yaw": -0.1}))
        assert wait_until(lambda: len(api.inbox.of(Steer)) == 5)
        assert api.inbox.of(StopCommand) == []
    assert wait_until(lambda: len(api.inbox.of(StopCommand)) == 1)
    [stop] = api.inbox.of(StopCommand)
    assert stop.source == "api" and "/ws/steer" in stop.reason
    assert [s.x for s in api.inbox.of(Steer)] == pytest.approx([0.0, 0.2, 0.4, 0.6, 0.8])


def test_bad_frames_get_an_error_frame_and_the_stream_goes_on(api):
    with connect(ws_url(api), open_timeout=5) as ws:
        for frame in ('{"x": 2, "y": 0, "yaw": 0}', "not json", '{"x": NaN, "y": 0, "yaw": 0}',
                      '{"x": 0, "y": 0, "yaw": 0, "z": 1}', "[1, 2, 3]", "x" * 5000):  # fmt: skip
            ws.send(frame)
            answer = json.loads(ws.recv(timeout=5))
            assert answer["type"] == "error" and answer["message"], frame
        ws.send(b'{"x": 0, "y": 0, "yaw": 0}')  # a binary frame is not a stick
        assert json.loads(ws.recv(timeout=5))["type"] == "error"
        ws.send(json.dumps({"x": 0.3, "y": 0, "yaw": 0}))
        assert wait_until(lambda: len(api.inbox.of(Steer)) == 1)
    assert wait_until(lambda: len(api.inbox.of(StopCommand)) == 1)


def test_a_websocket_that_never_steered_stops_nothing(api):
    with connect(ws_url(api), open_timeout=5) as ws:
        ws.send("{}")
        assert json.loads(ws.recv(timeout=5))["type"] == "error"
    api.post("/steer", {"x": 0, "y": 0, "yaw": 0})  # a marker after the close
    assert wait_until(lambda: len(api.inbox.of(Steer)) == 1)
    assert api.inbox.of(StopCommand) == []


def test_a_dropped_websocket_stops_the_robot(api):
    with connect(ws_url(api), open_timeout=5) as ws:
        ws.send(json.dumps({"x": 1.0, "y": 0, "yaw": 0}))
        assert wait_until(lambda: len(api.inbox.of(Steer)) == 1)
        ws.socket.shutdown(socket.SHUT_RDWR)  # no close frame: the connection just goes
        assert wait_until(lambda: len(api.inbox.of(StopCommand)) == 1)


# -- what the robot is about to do, and whether it got there ---------------------------------


def standing(x: float, y: float, yaw: float = 0.0, *, t: float, base_dx: float = 0.0) -> RobotState:
    """The robot standing in the canonical stance of (x, y, yaw) (p_fc 0.044 m)."""
    left = compose(Pose2(x, y, yaw), Pose2(0.0, 0.044, 0.0))
    right = compose(Pose2(x, y, yaw), Pose2(0.0, -0.044, 0.0))
    return RobotState(
        t=t,
        base=(x + base_dx, y, 0.23, 0.0, 0.0, yaw),
        left_foot=(left.x, left.y, 0.0, yaw),
        right_foot=(right.x, right.y, 0.0, yaw),
        contacts=Contacts(left=True, right=True),
        cop=None,
        fallen=False,
        step=5,
        walking=False,
    )


def test_plan_is_empty_before_the_navigator_says_anything_then_what_it_published(api):
    empty = api.client.get("/plan").json()
    assert empty["steps"] == [] and empty["rail"] is None and empty["command"] is None
    node = NavigatorNode(robot_navigator_params())
    node.on_step_request(StepRequest(t=3.0, i=2, left=(0.0, 0.044, 0.0), right=(0.0, -0.044, 0.0)))
    node.on_steer(Steer(t=1.0, x=1.0, y=0.0, yaw=0.0, source="test"), now=0.0)
    published = node.plan()
    api.bus.publish(PLAN_KEY, published)
    assert wait_until(lambda: api.client.get("/plan").json()["steps"] != [])
    plan = api.client.get("/plan").json()
    assert plan["command"] == "steer" and plan["age_s"] >= 0.0
    first = plan["steps"][0]
    assert set(first) == {"i", "swing", "left", "right", "com", "target", "s", "feasible",
                          "escape"}  # fmt: skip
    assert first["i"] == 2 and first["left"] == list(published.steps[0].left)
    assert plan["rail"]["start"] == [0.0, 0.0, 0.0] and plan["rail"]["i"] == 2
    assert plan["landing_area"]["swing"] == first["swing"]


def test_standing_waits_for_the_robot_to_settle_and_arrived_for_the_canonical_stance(api):
    api.post("/target", {"x": 0.5, "y": 0.2, "theta": 0.3})

    def report():
        return api.client.get("/state").json()

    # the last touchdown: no step in progress, but the base still 3 cm off the midpoint
    api.bus.publish(ROBOT_VIEW_KEY, standing(0.5, 0.2, 0.3, t=10.0, base_dx=0.03))
    assert wait_until(lambda: report()["step"] == 5)
    assert (report()["mode"], report()["arrived"]) == ("walking", False)
    # over the midpoint, but moving: 3 cm in 10 ms
    api.bus.publish(ROBOT_VIEW_KEY, standing(0.5, 0.2, 0.3, t=10.01))
    assert wait_until(lambda: report()["left_foot"] is not None)
    assert report()["mode"] == "walking"
    for k in range(2, 40):  # at rest: the smoothed speed decays
        api.bus.publish(ROBOT_VIEW_KEY, standing(0.5, 0.2, 0.3, t=10.0 + 0.01 * k))
    assert wait_until(lambda: report()["mode"] == "standing")
    assert report()["arrived"] is True
    # 2 cm short of the target: standing, not arrived
    for k in range(40, 80):
        api.bus.publish(ROBOT_VIEW_KEY, standing(0.48, 0.2, 0.3, t=10.0 + 0.01 * k))
    assert wait_until(lambda: report()["base"][0] == pytest.approx(0.48))
    assert (report()["mode"], report()["arrived"]) == ("standing", False)
    api.post("/stop")
    assert report()["arrived"] is False  # no target, nothing to have arrived at


def test_a_stop_from_the_navigator_clears_the_state_target(api):
    api.post("/target", {"x": 1, "y": 1})
    api.bus.publish(STOP_KEY, StopCommand(t=1.0, source="navigator", reason="heartbeat lost"))
    assert wait_until(lambda: api.client.get("/state").json()["target"] is None)
