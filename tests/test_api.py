"""The REST api against a real uvicorn server on loopback, over an InMemoryBus: commands,
state, health and docs (bad input: test_api_input.py; the harness: api_harness.py)."""

import math
from collections.abc import Iterator

import httpx
import pytest

from schemas import (
    MILESTONE_KEY,
    ROBOT_VIEW_KEY,
    STOP_KEY,
    TARGET_KEY,
    StopCommand,
    Target,
)
from services.api import DEFAULT_EXPECTED_SERVICES, create_app
from services.api.state import Snapshot, mode_of
from services.common.bus import InMemoryBus, InMemoryNetwork
from tests.api_harness import (
    BAD_TARGETS,
    Api,
    milestone,
    robot_state,
    running_api,
    serve,
)

__all__ = ["BAD_TARGETS"]  # tests/test_stack_e2e.py imports the table from here


@pytest.fixture
def api() -> Iterator[Api]:
    """A fresh api for one test."""
    with running_api() as running:
        yield running


# -- commands ---------------------------------------------------------------------------


def test_world_target_is_accepted_and_published(api):
    response = api.post("/target", {"x": 1.0, "y": -2.0, "theta": 0.5, "frame": "world"})
    assert response.status_code == 202, response.text
    body = response.json()
    assert (body["x"], body["y"], body["theta"], body["frame"]) == (1.0, -2.0, 0.5, "world")
    [published] = api.inbox.of(Target)
    assert (published.x, published.y, published.theta) == (1.0, -2.0, 0.5)
    assert (published.frame, published.source) == ("world", "api")
    assert published.t == body["t"]


def test_theta_and_frame_default_and_theta_wraps(api):
    body = api.post("/target", {"x": 1, "y": 0}).json()
    assert (body["theta"], body["frame"]) == (0.0, "world")
    assert api.post("/target", {"x": 0, "y": 1, "theta": 1.5 * math.pi}).json()[
        "theta"
    ] == pytest.approx(-0.5 * math.pi)
    assert api.post("/target", {"x": 0, "y": 1, "theta": -math.pi}).json()["theta"] == math.pi
    assert [target.theta for target in api.inbox.of(Target)] == pytest.approx(
        [0.0, -0.5 * math.pi, math.pi]
    )


def test_robot_frame_target_is_relative_to_the_measured_base(api):
    yaw = math.pi / 2
    api.bus.publish(ROBOT_VIEW_KEY, robot_state((1.0, 2.0, 0.8, 0.01, -0.02, yaw)))
    response = api.post("/target", {"x": 1.0, "y": 0.5, "theta": 3.0, "frame": "robot"})
    assert response.status_code == 202, response.text
    body = response.json()
    # One metre forward of a body facing +y, half a metre to its left (-x).
    assert (body["x"], body["y"]) == pytest.approx((0.5, 3.0))
    assert body["theta"] == pytest.approx(yaw + 3.0 - 2 * math.pi)
    assert body["frame"] == "world"
    [published] = api.inbox.of(Target)
    assert (published.x, published.y, published.theta) == pytest.approx(
        (0.5, 3.0, yaw + 3.0 - 2 * math.pi)
    )
    assert published.frame == "world"


def test_robot_frame_target_without_robot_state_is_a_conflict(api):
    response = api.post("/target", {"x": 1.0, "y": 0.0, "frame": "robot"})
    assert response.status_code == 409
    assert "robot state" in response.json()["detail"]
    assert api.inbox.of(Target) == []


def test_workspace_applies_to_the_world_frame_result(api):
    api.bus.publish(ROBOT_VIEW_KEY, robot_state((9.0, 0.0, 0.8, 0.0, 0.0, 0.0)))
    assert api.post("/target", {"x": 2.0, "y": 0.0}).status_code == 202  # 2 m from the origin
    response = api.post("/target", {"x": 2.0, "y": 0.0, "frame": "robot"})  # 11 m
    assert response.status_code == 422
    assert "workspace" in response.json()["message"]
    assert "11 m" in response.json()["message"]
    assert len(api.inbox.of(Target)) == 1


def test_workspace_radius_is_configurable():
    with running_api(workspace_radius_m=1.0) as api:
        assert api.post("/target", {"x": 0.6, "y": 0.8}).status_code == 202  # exactly 1 m
        assert api.post("/target", {"x": 0.6, "y": 0.81}).status_code == 422


def test_stop_is_published_and_clears_the_target(api):
    api.post("/target", {"x": 1, "y": 1})
    assert api.client.get("/state").json()["target"] is not None
    response = api.post("/stop")
    assert response.status_code == 202, response.text
    [stop] = api.inbox.of(StopCommand)
    assert stop.source == "api"
    assert response.json()["t"] == stop.t
    assert api.client.get("/state").json()["target"] is None


def test_a_late_echo_of_our_own_target_does_not_undo_a_stop(api):
    api.post("/target", {"x": 1, "y": 1})
    api.post("/stop")
    [own] = api.inbox.of(Target)
    api.bus.publish(TARGET_KEY, own)  # zenoh may deliver our own put back after the stop
    assert api.client.get("/state").json()["target"] is None


def test_publishing_on_a_closed_bus_is_a_503_not_a_500():
    network = InMemoryNetwork()
    api_bus = InMemoryBus(network)
    with serve(create_app(api_bus)) as url, httpx.Client(base_url=url) as client:
        api_bus.close()
        for response in (client.post("/target", json={"x": 1, "y": 1}), client.post("/stop")):
            assert response.status_code == 503
            assert "bus" in response.json()["detail"]


# -- state ------------------------------------------------------------------------------


def test_state_before_anything_is_heard(api):
    state = api.client.get("/state").json()
    assert state["mode"] == "unknown"  # not "standing": nothing says so yet
    for field in ("target", "com", "left_foot", "right_foot", "base", "step", "state_age_s"):
        assert state[field] is None, field
    assert state["services"] == dict.fromkeys(DEFAULT_EXPECTED_SERVICES, False)
    assert state["t"] > 0


def test_state_reflects_robot_state_and_milestone(api):
    measured = robot_state((0.3, -0.2, 0.79, 0.0, 0.0, 0.25), step=7, walking=True)
    api.bus.publish(ROBOT_VIEW_KEY, measured)
    api.bus.publish(MILESTONE_KEY, milestone())
    api.post("/target", {"x": 2, "y": 1, "theta": 0.1})
    api.monotonic.now += 0.25
    state = api.client.get("/state").json()
    assert state["mode"] == "walking"
    assert state["base"] == list(measured.base)
    assert state["left_foot"] == list(measured.left_foot)
    assert state["right_foot"] == list(measured.right_foot)
    assert state["com"] == [0.1, 0.0, 0.05]
    assert state["step"] == 7
    assert state["state_age_s"] == pytest.approx(0.25)
    assert (state["target"]["x"], state["target"]["y"], state["target"]["frame"]) == (
        2.0,
        1.0,
        "world",
    )


def test_mode_follows_the_robot_state(api):
    api.bus.publish(ROBOT_VIEW_KEY, robot_state(walking=False))
    api.bus.publish(MILESTONE_KEY, milestone("left"))  # the robot's word wins
    assert api.client.get("/state").json()["mode"] == "standing"
    api.bus.publish(ROBOT_VIEW_KEY, robot_state(walking=True))
    assert api.client.get("/state").json()["mode"] == "walking"
    api.bus.publish(ROBOT_VIEW_KEY, robot_state(walking=True, fallen=True))
    assert api.client.get("/state").json()["mode"] == "fallen"


def test_mode_from_milestones_without_robot_state(api):
    api.bus.publish(MILESTONE_KEY, milestone("right"))
    assert api.client.get("/state").json()["mode"] == "walking"
    api.monotonic.now += 1.5  # no milestone for longer than a second
    assert api.client.get("/state").json()["mode"] == "standing"
    api.bus.publish(MILESTONE_KEY, milestone(None))  # double support
    assert api.client.get("/state").json()["mode"] == "standing"


def test_mode_of_prefers_a_walking_field_and_falls_back_to_milestones():
    class LegacyState:  # a RobotState from before the walking field
        fallen = False

    legacy = Snapshot(robot_state=LegacyState(), milestone=milestone(), milestone_at=10.0)  # type: ignore[arg-type]
    assert mode_of(legacy, now=10.5, walking_window_s=1.0) == "walking"
    assert mode_of(legacy, now=11.5, walking_window_s=1.0) == "standing"
    standing = Snapshot(robot_state=robot_state(), milestone=milestone(), milestone_at=10.0)
    assert mode_of(standing, now=10.5, walking_window_s=1.0) == "standing"
    assert mode_of(Snapshot(), now=10.5, walking_window_s=1.0) == "unknown"
    double_support = Snapshot(milestone=milestone(None), milestone_at=10.0)
    assert mode_of(double_support, now=10.5, walking_window_s=1.0) == "standing"


def test_targets_of_other_senders_show_in_state(api):
    api.bus.publish(TARGET_KEY, Target(t=1, x=3, y=4, theta=0.2, source="operator"))
    assert api.client.get("/state").json()["target"]["source"] == "operator"
    # Robot-frame ones are resolved against the measured pose, as the navigator does.
    api.bus.publish(ROBOT_VIEW_KEY, robot_state((1.0, 1.0, 0.8, 0.0, 0.0, math.pi)))
    api.bus.publish(TARGET_KEY, Target(t=2, x=1, y=0, frame="robot", source="operator"))
    target = api.client.get("/state").json()["target"]
    assert (target["x"], target["y"], target["frame"]) == pytest.approx((0.0, 1.0, "world"))
    api.bus.publish(STOP_KEY, StopCommand(t=3, source="operator"))
    assert api.client.get("/state").json()["target"] is None


# -- health and docs --------------------------------------------------------------------


def test_health_names_missing_services_until_all_are_alive(api):
    response = api.client.get("/health")
    assert response.status_code == 503
    assert response.json()["missing"] == list(DEFAULT_EXPECTED_SERVICES)
    assert "navigator" in response.json()["detail"]
    tokens = [api.bus.declare_liveliness(name) for name in DEFAULT_EXPECTED_SERVICES[:-1]]
    response = api.client.get("/health")
    assert response.status_code == 503
    assert response.json()["missing"] == ["recorder"]
    assert response.json()["detail"] == "missing services: recorder"
    tokens.append(api.bus.declare_liveliness("recorder"))
    response = api.client.get("/health")
    assert response.status_code == 200, response.text
    assert response.json()["services"] == dict.fromkeys(DEFAULT_EXPECTED_SERVICES, True)
    assert api.client.get("/state").json()["services"]["recorder"] is True
    tokens[0].close()  # the navigator dies
    assert api.client.get("/health").json()["missing"] == ["navigator"]


def test_health_expects_only_the_configured_services():
    with running_api(expected_services=("robot",)) as api:
        assert api.client.get("/health").json()["missing"] == ["robot"]
        with api.bus.declare_liveliness("robot"):
            assert api.client.get("/health").status_code == 200
            assert api.client.get("/state").json()["services"] == {"robot": True}


def test_docs_and_openapi_are_served(api):
    docs = api.client.get("/docs")
    assert docs.status_code == 200
    assert "swagger" in docs.text.lower()
    schema = api.client.get("/openapi.json").json()
    assert {"/target", "/stop", "/state", "/health"} <= set(schema["paths"])
    request_schema = schema["components"]["schemas"]["TargetRequest"]
    assert request_schema["additionalProperties"] is False


def test_docs_load_everything_from_the_api_itself(api):
    """Swagger UI and ReDoc work offline: every script and stylesheet they name is served by
    the api, none comes from another host."""
    import re

    for page in ("/docs", "/redoc"):
        html = api.client.get(page).text
        assets = re.findall(r'(?:src|href)="([^"]+)"', html) + re.findall(r"url: '([^']+)'", html)
        assert not [a for a in assets if a.startswith(("http:", "https:", "//"))], (page, assets)
        scripts = [a for a in assets if a.endswith((".js", ".css"))]
        assert scripts, page
        for asset in scripts:
            response = api.client.get(asset)
            assert response.status_code == 200 and len(response.content) > 10_000, asset
