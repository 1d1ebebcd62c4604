"""schemathesis against the api's own OpenAPI: a real uvicorn (the api's own server, with its
timeouts and checks) over an InMemoryBus, >= 100 generated cases per operation, every check
(no 5xx, status codes, content types, headers and bodies as the spec declares them,
authentication enforced); then a corpus of unicode and byte edge cases, 0 server errors."""

import json
import socket
from collections import Counter
from collections.abc import Iterator

import httpx
import pytest
from hypothesis import HealthCheck, settings

# A dev dependency (pyproject's [dev] extra); skipped, not failed, where it is not installed.
schemathesis = pytest.importorskip("schemathesis", reason="pip install schemathesis")
from schemathesis.checks import positive_data_acceptance  # noqa: E402

from schemas import ROBOT_VIEW_KEY  # noqa: E402
from services.api import DEFAULT_EXPECTED_SERVICES, ApiSettings, create_app  # noqa: E402
from services.api.ratelimit import RateLimit  # noqa: E402
from services.common.bus import InMemoryBus, InMemoryNetwork  # noqa: E402
from tests.api_harness import robot_state  # noqa: E402
from tests.test_security_http import serve_guarded as serve  # noqa: E402
from tests.waiting import PATIENCE_S  # noqa: E402

TOKEN = "schemathesis-token-0123456789abcdef"
# Large enough that the generated cases exercise validation rather than the rate limit
# (which tests/test_security_api.py covers); 429 is declared all the same.
GENEROUS = RateLimit(rate_per_s=10_000.0, burst=10_000)
CASES_PER_OPERATION = 100
# The one check left out: a target outside the workspace circle (x^2 + y^2 > r^2, a setting)
# is schema-valid but refused with a declared 422; JSON Schema cannot say "within a circle".
EXCLUDED = [positive_data_acceptance]


def make_app(network: InMemoryNetwork):
    settings = ApiSettings(
        api_token=TOKEN,
        target_rate=GENEROUS,
        stop_rate=GENEROUS,
        steer_rate=GENEROUS,
        refusal_rate=GENEROUS,
    )
    return create_app(InMemoryBus(network), settings)


schema = schemathesis.openapi.from_dict(make_app(InMemoryNetwork()).openapi())
# Valid and invalid inputs both (bad input is the point): 100 cases of each per operation
# with a body; GET /state and /health take no input, so one case each is all there is.
schema.config.generation.update(modes=list(schemathesis.GenerationMode))


@pytest.fixture(scope="module")
def api_url() -> Iterator[str]:
    network = InMemoryNetwork()
    with serve(make_app(network)) as url:
        robot = InMemoryBus(network)
        # every service up (a 503 /health is declared but counts as a server error) and a
        # robot state, so robot-frame targets are accepted rather than all 409
        for service in DEFAULT_EXPECTED_SERVICES:
            robot.declare_liveliness(service)
        robot.publish(ROBOT_VIEW_KEY, robot_state())
        yield url
        robot.close()


@schema.parametrize()
@settings(
    max_examples=CASES_PER_OPERATION,
    deadline=None,
    suppress_health_check=list(HealthCheck),
    derandomize=True,  # the same cases on every run: a failure is reproducible
)
def test_every_operation_conforms(case, api_url):
    case.call_and_validate(
        base_url=api_url,
        headers={"Authorization": f"Bearer {TOKEN}"},
        excluded_checks=EXCLUDED,
    )


def test_the_schema_covers_every_route(api_url):
    spec = httpx.get(f"{api_url}/openapi.json").json()
    assert set(spec["paths"]) == {"/target", "/stop", "/steer", "/state", "/plan", "/health"}


@pytest.mark.parametrize(
    ("path", "body"), [("/target", {"x": 0.1, "y": 0.0}), ("/stop", None)], ids=["target", "stop"]
)
def test_the_guards_answers_conform_too(path, body):
    """401 and 429 never come up above (a token and a generous budget): made here, and
    checked by the same schemathesis checks, headers included."""
    tight = RateLimit(rate_per_s=0.001, burst=1)
    network = InMemoryNetwork()
    settings = ApiSettings(api_token=TOKEN, target_rate=tight, stop_rate=tight)
    kwargs = {} if body is None else {"body": body, "media_type": "application/json"}
    with serve(create_app(InMemoryBus(network), settings)) as url:
        operation = schema[path]["POST"]
        unauthorized = operation.Case(**kwargs).call(base_url=url)
        assert unauthorized.status_code == 401
        operation.Case(**kwargs).validate_response(unauthorized, excluded_checks=EXCLUDED)
        bearer = {"Authorization": f"Bearer {TOKEN}"}
        statuses = []
        for _ in range(2):
            response = operation.Case(headers=bearer, **kwargs).call(base_url=url)
            operation.Case(headers=bearer, **kwargs).validate_response(
                response, excluded_checks=EXCLUDED
            )
            statuses.append(response.status_code)
        assert statuses == [202, 429]


# -- unicode and byte edge cases ----------------------------------------------------------------
# Raw bodies: JSON escapes of lone surrogates, raw surrogate bytes (CESU), a BOM, overlong and
# truncated UTF-8, NUL in strings and raw, in values and in keys.
EDGE_BODIES: list[bytes] = [
    b'{"x": "\\ud800"}',
    b'{"x": "\\udfff", "y": 0}',
    b'{"x": 0, "y": 0, "frame": "\\ud800"}',
    b'{"\\ud800": 1, "x": 0, "y": 0}',
    b'{"x": 0, "y": 0, "frame": "\\udbff\\udbff"}',
    b'{"x": 0, "y": 0, "frame": "\xed\xa0\x80"}',
    b"\xef\xbb\xbf" + b'{"x": 0.1, "y": 0}',
    b"\xff\xfe" + '{"x": 0.1, "y": 0}'.encode("utf-16-le"),
    '{"x": 0.1, "y": 0}'.encode("utf-16"),
    '{"x": 0.1, "y": 0}'.encode("utf-32"),
    b'{"x": 0, "y": 0, "frame": "\xc0\xaf"}',
    b'{"x": 0, "y": 0, "frame": "\xe0\x80\xaf"}',
    b'{"x": 0, "y": 0, "frame": "\xf0\x80\x80\xaf"}',
    b'{"x": 0, "y": 0, "frame": "\xc3"}',
    b'{"x": 0, "y": 0, "frame": "\\u0000"}',
    b'{"x": 0, "y": 0, "frame": "a\x00b"}',
    b'{"x": 0\x00, "y": 0}',
    b"\x00",
    b'{"x": "\\u0000\\ud800\\uffff\\ufffe"}',
    b'{"vx": "\\ud800"}',
    b'{"vx": 0.1, "\\u0000": 1}',
    '{"x": 0, "y": 0, "frame": "\u202e\U0001f916"}'.encode(),
]
# Raw request heads: odd bytes in the path, the query, and header values.
EDGE_HEADS: list[bytes] = [
    b"GET /state?x=%ED%A0%80 HTTP/1.1",
    b"GET /%ED%A0%80 HTTP/1.1",
    b"GET /%00 HTTP/1.1",
    b"GET /monitor/%C0%AF..%C0%AFetc HTTP/1.1",
    b"GET /monitor/%00 HTTP/1.1",
    b"GET /state\xed\xa0\x80 HTTP/1.1",
    b"POST /stop?%FF HTTP/1.1",
]
EDGE_HEADERS: list[bytes] = [
    b"Authorization: Bearer \xed\xa0\x80",
    b"Authorization: Bearer \xff\xfe",
    b"Origin: http://\xed\xa0\x80",
    b"Content-Type: application/json; charset=\xff",
    b"X-Forwarded-For: \xc0\xaf",
]


def raw_exchange(url: str, request: bytes) -> tuple[int, bytes]:
    """Send ``request`` as is on a fresh connection; the status code and body answered."""
    host, port = url.removeprefix("http://").split(":")
    with socket.create_connection((host, int(port)), timeout=PATIENCE_S) as sock:
        sock.sendall(request)
        answer = b""
        while chunk := sock.recv(65536):
            answer += chunk
    head, _, body = answer.partition(b"\r\n\r\n")
    return int(head.split(b" ", 2)[1]), body


def request_bytes(head: bytes, headers: list[bytes], body: bytes = b"") -> bytes:
    lines = [head, b"Host: 127.0.0.1", b"Connection: close", *headers]
    if body or head.startswith(b"POST"):
        lines.append(b"Content-Length: %d" % len(body))
    return b"\r\n".join(lines) + b"\r\n\r\n" + body


def assert_answered_safely(status: int, body: bytes, what: object) -> None:
    assert status < 500, (what, status, body[:300])
    if status >= 400 and body and not body.startswith(b"Invalid HTTP request"):
        json.loads(body)  # a JSON body (h11's own 400 for an unparseable head is plain text)


def test_unicode_and_byte_edge_cases_get_no_server_error(api_url):
    bearer = f"Authorization: Bearer {TOKEN}".encode()
    statuses = []
    for path in ("/target", "/stop", "/steer"):
        for content_type in (b"application/json", b"application/json; charset=utf-8"):
            for body in EDGE_BODIES:
                head = b"POST " + path.encode() + b" HTTP/1.1"
                request = request_bytes(head, [bearer, b"Content-Type: " + content_type], body)
                status, answer = raw_exchange(api_url, request)
                assert_answered_safely(status, answer, (path, body))
                statuses.append(status)
    for head in EDGE_HEADS:
        status, answer = raw_exchange(api_url, request_bytes(head, [bearer]))
        assert_answered_safely(status, answer, head)
        statuses.append(status)
    for header in EDGE_HEADERS:
        for head in (b"GET /state HTTP/1.1", b"POST /stop HTTP/1.1"):
            status, answer = raw_exchange(api_url, request_bytes(head, [header]))
            assert_answered_safely(status, answer, header)
            statuses.append(status)
    print(f"{len(statuses)} edge cases: {dict(sorted(Counter(statuses).items()))}")
