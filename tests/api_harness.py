"""The api under test: its app over an InMemoryBus served by a real uvicorn on loopback, a
client of it, the test's probe bus, and the messages and bad inputs the api tests send."""

import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import httpx
import uvicorn
from fastapi import FastAPI

from schemas import (
    STOP_KEY,
    TARGET_KEY,
    Milestone,
    RobotState,
)
from schemas.messages import Message
from services.api import ApiSettings, create_app
from services.common.bus import InMemoryBus, InMemoryNetwork
from tests import messages
from tests.messages import standing_state
from tests.servers import serve_in_thread
from tests.waiting import PATIENCE_S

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
