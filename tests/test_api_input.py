"""Bad input to the REST api on a real uvicorn (malformed, oversized, non-finite, unknown
fields) is a clear 4xx naming the problem, and the JSON helpers behind it."""

import json
import math
from collections.abc import Iterator
from typing import Annotated

import httpx
import pytest
from fastapi import FastAPI
from pydantic import BaseModel, Field

from schemas import (
    ROBOT_VIEW_KEY,
    Target,
)
from services.api import create_app
from services.api.errors import json_safe, parse_json_strict, validation_error_handler
from services.common.bus import InMemoryBus
from tests.api_harness import (
    BAD_TARGETS,
    JSON,
    LIMIT,
    Api,
    robot_state,
    running_api,
    serve,
)

# -- bad input ----------------------------------------------------------------------------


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
