"""The REST api against a real uvicorn server on loopback, over an InMemoryBus."""

import json
import math
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Annotated

import httpx
import pytest
import uvicorn
from fastapi import FastAPI
from pydantic import BaseModel, Field

from schemas import (
    MILESTONE_KEY,
    ROBOT_VIEW_KEY,
    STOP_KEY,
    TARGET_KEY,
    Milestone,
    RobotState,
    StopCommand,
    Target,
)
from schemas.messages import Message
from services.api import DEFAULT_EXPECTED_SERVICES, ApiSettings, create_app
from services.api.errors import json_safe, parse_json_strict, validation_error_handler
from services.api.state import Snapshot, mode_of
from services.common.bus import InMemoryBus, InMemoryNetwork
from tests import messages
from tests.messages import standing_state
from tests.servers import serve_in_thread
from tests.waiting import PATIENCE_S, wait_until  # noqa: F401 - the api tests import it from here

LIMIT = 64 * 1024


@contextmanager
def serve(app: FastAPI) -> Iterator[str]:
    """Run ``app`` under plain uvicorn on a free loopback port in a thread; yields its URL."""
    with serve_in_thread(
        lambda _port: uvicorn.Server(uvicorn.Config(app, lifespan="on", log_level="warning"))
    ) as url:
        yield url


class Inbox:
    """Collects the messages of one key from any thread."""

    def __init__(self) -> None:
        self.messages: list[Message] = []
        self._lock = threading.Lock()

    def __call__(self, _key: str, message: Message) -> None:
        with self._lock:
            self.messages.append(message)

    def of(self, kind: type[Message]) -> list[Message]:
        with self._lock:
            return [message for message in self.messages if isinstance(message, kind)]


class FakeClock:
    """A monotonic clock (s) that moves only when told."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


@dataclass
class ServedApi:
    """An api app over an InMemoryBus, served on loopback: its URL, a client of it, and the
    test's bus (``probe``) with the ``inbox`` of what the api published on the keys heard."""

    url: str
    app: FastAPI
    client: httpx.Client
    probe: InMemoryBus
    inbox: Inbox


@contextmanager
def served_api(
    settings: ApiSettings, heard: Sequence[str] = (TARGET_KEY, STOP_KEY)
) -> Iterator[ServedApi]:
    """``create_app`` with ``settings`` over an InMemoryBus under plain uvicorn; the probe bus
    on the same network collects every message on the ``heard`` keys. Both buses close on
    exit."""
    network = InMemoryNetwork()
    api_bus, probe = InMemoryBus(network), InMemoryBus(network)
    try:
        inbox = Inbox()
        for key in heard:
            probe.subscribe(key, inbox)
        app = create_app(api_bus, settings)
        with serve(app) as url, httpx.Client(base_url=url, timeout=PATIENCE_S) as client:
            yield ServedApi(url, app, client, probe, inbox)
    finally:
        api_bus.close()
        probe.close()


@dataclass
class Api:
    url: str
    client: httpx.Client
    bus: InMemoryBus  # the test's side of the network
    monotonic: FakeClock
    inbox: Inbox

    def post(self, path: str, body: object = None, **kwargs: object) -> httpx.Response:
        if body is not None:
            kwargs["json"] = body
        return self.client.post(path, **kwargs)  # type: ignore[arg-type]


@contextmanager
def running_api(**settings: object) -> Iterator[Api]:
    monotonic = FakeClock()
    with served_api(ApiSettings(monotonic=monotonic, **settings)) as served:  # type: ignore[arg-type]
        yield Api(served.url, served.client, served.probe, monotonic, served.inbox)


@pytest.fixture
def api() -> Iterator[Api]:
    with running_api() as running:
        yield running


def robot_state(
    base: tuple[float, ...] = (0.0, 0.0, 0.8, 0.0, 0.0, 0.0),
    *,
    fallen: bool = False,
    walking: bool = False,
    step: int = 3,
) -> RobotState:
    x, y, yaw = base[0], base[1], base[5]
    return standing_state(
        x, y, yaw, t=12.5, base=base, cop=(x, y), fallen=fallen, step=step, walking=walking
    )


def milestone(swing: str | None = "left") -> Milestone:
    return messages.milestone(
        4, t=12.0, swing=swing, left=(0.2, 0.1, 0.0), com=(0.1, 0.0, 0.05), target=(1.0, 0.0, 0.0)
    )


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
    assert state["mode"] == "standing"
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


# -- bad input ----------------------------------------------------------------------------

JSON = {"content-type": "application/json"}

# (name, raw body, headers, words the 422 message must contain)
BAD_TARGETS: list[tuple[str, bytes, dict[str, str], tuple[str, ...]]] = [
    ("unknown field", b'{"x": 1, "y": 2, "z": 3}', JSON, ("body.z", "Extra inputs")),
    ("missing y", b'{"x": 1}', JSON, ("body.y", "required")),
    ("string number", b'{"x": "1", "y": 2}', JSON, ("body.x", "valid number")),
    ("string theta", b'{"x": 1, "y": 2, "theta": "0"}', JSON, ("body.theta",)),
    ("boolean", b'{"x": true, "y": 2}', JSON, ("body.x", "valid number")),
    ("null", b'{"x": null, "y": 2}', JSON, ("body.x",)),
    ("array for number", b'{"x": [1], "y": 2}', JSON, ("body.x",)),
    ("NaN", b'{"x": NaN, "y": 2}', JSON, ("NaN", "finite")),
    ("Infinity", b'{"x": 1, "y": Infinity}', JSON, ("Infinity", "finite")),
    ("-Infinity", b'{"x": 1, "y": 0, "theta": -Infinity}', JSON, ("-Infinity", "finite")),
    ("1e400", b'{"x": 1e400, "y": 2}', JSON, ("1e400", "finite")),
    ("-1e400", b'{"x": 0, "y": -1e400}', JSON, ("-1e400", "finite")),
    ("integer beyond float", b'{"x": 1' + b"0" * 400 + b', "y": 0}', JSON, ("body.x",)),
    ("integer beyond parser", b'{"x": 1' + b"0" * 5000 + b', "y": 0}', JSON, ("invalid JSON",)),
    ("unknown frame", b'{"x": 1, "y": 2, "frame": "moon"}', JSON, ("body.frame", "world")),
    ("frame not a string", b'{"x": 1, "y": 2, "frame": 1}', JSON, ("body.frame",)),
    ("array body", b"[1, 2]", JSON, ("body", "dictionary")),
    ("number body", b"1", JSON, ("body", "dictionary")),
    ("empty body", b"", JSON, ("body", "required")),
    ("truncated JSON", b'{"x": 1,', JSON, ("invalid JSON",)),
    ("trailing garbage", b'{"x": 1, "y": 2} x', JSON, ("invalid JSON", "Extra data")),
    ("single quotes", b"{'x': 1, 'y': 2}", JSON, ("invalid JSON",)),
    ("duplicate key", b'{"x": 1, "y": 2, "x": 9}', JSON, ("duplicate key", "x")),
    ("deep nesting", b"[" * 60000, JSON, ("invalid JSON",)),
    ("bad UTF-8", b'{"x": 1, "y": 2, "frame": "\xff"}', JSON, ("invalid JSON",)),
    ("beyond workspace", b'{"x": 8, "y": 8}', JSON, ("workspace", "11.3137")),
    ("far beyond workspace", b'{"x": 1e308, "y": 1e308}', JSON, ("workspace",)),
    ("robot frame beyond", b'{"x": 1e308, "y": 0, "frame": "robot"}', JSON, ("workspace",)),
    (
        "robot frame overflow",  # cos(yaw) dx - sin(yaw) dy overflows to inf
        b'{"x": 1.7e308, "y": -1.7e308, "theta": 1.7e308, "frame": "robot"}',
        JSON,
        ("workspace", "inf"),
    ),
    # Bodies that are not application/json are 415: tests/test_security_http.py.
]


@pytest.fixture(scope="module")
def shared_api() -> Iterator[Api]:
    """One server for the table of bad inputs: nothing there changes the api's state."""
    with running_api() as api:
        api.bus.publish(ROBOT_VIEW_KEY, robot_state((1.0, 0.0, 0.8, 0.0, 0.0, 0.3)))
        yield api


@pytest.mark.parametrize(
    ("body", "headers", "words"),
    [row[1:] for row in BAD_TARGETS],
    ids=[row[0] for row in BAD_TARGETS],
)
def test_bad_targets_are_422_naming_the_problem(shared_api, body, headers, words):
    response = shared_api.client.post("/target", content=body, headers=headers)
    assert response.status_code == 422, response.text
    assert response.headers["content-type"] == "application/json"
    report = response.json()
    assert report["detail"], report
    for word in words:
        assert word in report["message"], (word, report["message"])
    assert not shared_api.inbox.of(Target)


def test_every_bad_input_echo_is_strict_json(shared_api):
    """Whatever was sent, the 422 body parses with a JSON parser that refuses NaN."""
    for _name, body, headers, _words in BAD_TARGETS:
        text = shared_api.client.post("/target", content=body, headers=headers).text
        json.loads(text, parse_constant=lambda name, text=text: pytest.fail(f"{name}: {text}"))


def padded(size: int) -> bytes:
    """A valid target body of exactly ``size`` bytes (JSON whitespace pads it)."""
    body = b'{"x": 1, "y": 2}'
    return body[:-1] + b" " * (size - len(body)) + b"}"


def test_bodies_over_64_kib_are_413(shared_api):
    response = shared_api.client.post("/target", content=padded(LIMIT + 1), headers=JSON)
    assert response.status_code == 413
    assert "too large" in response.json()["detail"]
    assert "Content-Length" in response.json()["detail"]


def test_streamed_bodies_over_64_kib_are_413(shared_api):
    def chunks() -> Iterator[bytes]:  # no Content-Length: chunked transfer encoding
        body = padded(2 * LIMIT)
        for start in range(0, len(body), 4096):
            yield body[start : start + 4096]

    response = shared_api.client.post("/target", content=chunks(), headers=JSON)
    assert response.request.headers.get("transfer-encoding") == "chunked"
    assert response.status_code == 413
    assert f"more than {LIMIT} bytes" in response.json()["detail"]
    assert not shared_api.inbox.of(Target)


def test_a_body_of_exactly_64_kib_is_accepted():
    with running_api() as api:
        assert api.client.post("/target", content=padded(LIMIT), headers=JSON).status_code == 202

        def chunks() -> Iterator[bytes]:
            yield padded(LIMIT)

        assert api.client.post("/target", content=chunks(), headers=JSON).status_code == 202
        assert len(api.inbox.of(Target)) == 2


class Lenient(BaseModel):
    """A model parsed by FastAPI's own json.loads, which lets NaN and 1e400 through."""

    x: Annotated[float, Field(allow_inf_nan=False)]


def add_lenient_route(app: FastAPI) -> None:
    @app.post("/lenient")
    def lenient(body: Lenient) -> dict[str, float]:
        return {"x": body.x}


@pytest.mark.parametrize("literal", [b"NaN", b"Infinity", b"-Infinity", b"1e400"])
def test_fastapi_alone_answers_500_to_non_finite_input(literal):
    """The trap the api's handler closes: the default 422 body cannot be encoded."""
    app = FastAPI()
    add_lenient_route(app)
    with serve(app) as url, httpx.Client(base_url=url) as client:
        response = client.post("/lenient", content=b'{"x": ' + literal + b"}", headers=JSON)
    assert response.status_code == 500


@pytest.mark.parametrize("literal", [b"NaN", b"Infinity", b"-Infinity", b"1e400"])
def test_the_validation_handler_makes_non_finite_input_a_422(literal):
    app = create_app(InMemoryBus())
    add_lenient_route(app)  # a route without the strict parser: NaN reaches pydantic
    with serve(app) as url, httpx.Client(base_url=url) as client:
        response = client.post("/lenient", content=b'{"x": ' + literal + b"}", headers=JSON)
    assert response.status_code == 422, response.text
    [item] = response.json()["detail"]
    assert item["loc"] == ["body", "x"]
    assert item["input"] in ("nan", "inf", "-inf")
    assert "finite" in response.json()["message"]


def test_unexpected_errors_are_a_json_500():
    app = create_app(InMemoryBus())

    @app.get("/boom")
    def boom() -> None:
        raise RuntimeError("a bug")

    with serve(app) as url, httpx.Client(base_url=url) as client:
        response = client.get("/boom")
    assert response.status_code == 500
    assert response.json() == {"detail": "internal error (see the api log)"}


# -- pure helpers -----------------------------------------------------------------------


def test_json_safe_output_always_encodes():
    nested: list = []
    for _ in range(50):
        nested = [nested]
    hostile = {
        "nan": math.nan,
        "inf": [math.inf, -math.inf],
        "bytes": b"\xff\x00",
        "big": 10**400,
        "long": "y" * 10_000,
        "deep": nested,
        "object": object(),
        1: (1.5, None, True),
    }
    text = json.dumps(json_safe(hostile), allow_nan=False)
    assert len(text) < 2000
    assert json_safe(math.nan) == "nan" and json_safe(-math.inf) == "-inf"
    assert json_safe({"a": [1, 2.5, "s", None, False]}) == {"a": [1, 2.5, "s", None, False]}


@pytest.mark.parametrize(
    "text", ["NaN", "[Infinity]", '{"a": -Infinity}', "1e400", "-1e999", '{"a": 1, "a": 2}']
)
def test_parse_json_strict_refuses_what_json_loads_accepts(text):
    json.loads(text)  # Python's parser takes it
    with pytest.raises(json.JSONDecodeError):
        parse_json_strict(text.encode())


def test_parse_json_strict_keeps_valid_json():
    assert parse_json_strict(b'{"x": 1e300, "y": -2, "z": [0.5]}') == {
        "x": 1e300,
        "y": -2,
        "z": [0.5],
    }


def test_the_validation_handler_survives_unencodable_errors():
    """Called directly, with error contents FastAPI never builds: still a 422."""
    import asyncio

    from fastapi.exceptions import RequestValidationError
    from starlette.requests import Request

    scope = {"type": "http", "method": "POST", "path": "/x", "headers": [], "query_string": b""}
    error = RequestValidationError(
        [{"type": "t", "loc": ("body", object()), "msg": "m", "input": {math.nan: b"\xff"}}]
    )
    response = asyncio.run(validation_error_handler(Request(scope), error))
    assert response.status_code == 422
    json.loads(response.body)
