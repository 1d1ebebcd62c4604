"""The api's HTTP defences on a real uvicorn (``services.api.server.api_server``, the server
``railstep api`` runs) over real loopback sockets: no proxy trust, Host and Origin checks,
JSON-only commands, read timeouts and the connection cap."""

import re
import socket
import time
from collections import Counter
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager

import httpx
import pytest
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from schemas import STOP_KEY
from services.api import ApiSettings, create_app
from services.api.origin import host_name
from services.api.ratelimit import RateLimit
from services.api.server import (
    DEFAULT_BODY_TIMEOUT_S,
    DEFAULT_HEADER_TIMEOUT_S,
    DEFAULT_IDLE_TIMEOUT_S,
    DEFAULT_MAX_CONNECTIONS,
    HttpLimits,
    api_server,
    connection_cap,
)
from services.common.bus import InMemoryBus, InMemoryNetwork
from tests.api_harness import FakeClock, Inbox
from tests.servers import serve_in_thread
from tests.waiting import PATIENCE_S, wait_until

TARGET = {"x": 0.5, "y": 0.0}
# Short read timeouts where a test would otherwise wait for the defaults (5 s each).
QUICK = HttpLimits(header_timeout_s=1.0, body_timeout_s=1.0, idle_timeout_s=1.0)


@contextmanager
def serve_guarded(app, limits: HttpLimits = QUICK) -> Iterator[str]:
    """``app`` under ``api_server`` on a free loopback port in a thread; yields its URL."""
    with serve_in_thread(
        lambda port: api_server(app, "127.0.0.1", port, limits, lifespan="on", log_level="warning")
    ) as url:
        yield url


@contextmanager
def guarded_api(limits: HttpLimits = QUICK, **settings: object) -> Iterator[tuple[str, Inbox]]:
    """An api over an InMemoryBus served by ``api_server``; yields (url, stops seen)."""
    network = InMemoryNetwork()
    api_bus, probe = InMemoryBus(network), InMemoryBus(network)
    stops = Inbox()
    probe.subscribe(STOP_KEY, stops)
    settings.setdefault("expected_services", ())
    app = create_app(api_bus, ApiSettings(**settings))  # type: ignore[arg-type]
    try:
        with serve_guarded(app, limits) as url:
            yield url, stops
    finally:
        api_bus.close()
        probe.close()


def port_of(url: str) -> int:
    return int(url.rsplit(":", 1)[1])


# -- proxy headers ---------------------------------------------------------------------------
def test_spoofed_x_forwarded_for_is_rate_limited_like_plain_targets():
    """200 targets with a fresh X-Forwarded-For each buy nothing over 200 without."""
    clock = FakeClock()  # stands still: only the burst can be accepted
    accepted: dict[str, int] = {}
    with guarded_api(monotonic=clock) as (url, _), httpx.Client(base_url=url) as client:
        for name, spoof in (("plain", False), ("spoofed", True)):
            codes = Counter(
                client.post(
                    "/target",
                    json=TARGET,
                    headers={"X-Forwarded-For": f"10.{i // 250}.{i % 250}.1"} if spoof else {},
                ).status_code
                for i in range(200)
            )
            assert set(codes) <= {202, 429}, codes
            accepted[name] = codes[202]
            clock.now += 60.0  # a full bucket again for the next round
    print(f"targets accepted of 200: {accepted}")
    burst = ApiSettings().target_rate.burst
    assert accepted == {"plain": burst, "spoofed": burst}


def test_a_trusted_proxy_is_believed():
    """With the proxy named (--trusted-proxy), its X-Forwarded-For tells clients apart."""
    clock = FakeClock()
    trusting = HttpLimits(trusted_proxies=("127.0.0.1",))
    tight = RateLimit(rate_per_s=1.0, burst=1)
    api = guarded_api(trusting, monotonic=clock, target_rate=tight)
    with api as (url, _), httpx.Client(base_url=url) as client:
        codes = [
            client.post("/target", json=TARGET, headers={"X-Forwarded-For": f"10.0.0.{i}"})
            for i in range(3)
        ]
    assert [response.status_code for response in codes] == [202, 202, 202]


def test_the_defaults_are_as_documented():
    limits = HttpLimits()
    assert (limits.header_timeout_s, limits.body_timeout_s, limits.idle_timeout_s) == (
        DEFAULT_HEADER_TIMEOUT_S,
        DEFAULT_BODY_TIMEOUT_S,
        DEFAULT_IDLE_TIMEOUT_S,
    )
    assert (DEFAULT_HEADER_TIMEOUT_S, DEFAULT_BODY_TIMEOUT_S, DEFAULT_IDLE_TIMEOUT_S) == (5, 5, 5)
    assert limits.header_timeout_s + limits.body_timeout_s <= 10.0  # closed within 10 s
    assert limits.trusted_proxies == ()
    assert DEFAULT_MAX_CONNECTIONS == 4096
    assert connection_cap(limits, 1024) == 1024 - 256  # never the whole file limit
    server = api_server(object(), "127.0.0.1", 0, limits)
    assert server.config.proxy_headers is False
    with pytest.raises(ValueError):
        HttpLimits(header_timeout_s=0)
    with pytest.raises(ValueError):
        HttpLimits(max_connections=0)


# -- Host, Origin, content type ---------------------------------------------------------------
@pytest.mark.parametrize(
    ("host", "name"),
    [("localhost:8000", "localhost"), ("[::1]:80", "::1"), ("127.0.0.1", "127.0.0.1"),
     ("EVIL.example:80", "evil.example"), ("::1", "::1")],
)  # fmt: skip
def test_host_names(host, name):
    assert host_name(host) == name


@pytest.mark.parametrize(
    "host", ["evil.example", "rebind.attacker.test:8000", "127.0.0.1.nip.io", "", "localhost.evil"]
)
def test_a_foreign_host_is_refused_everywhere(host):
    """DNS rebinding: a page of evil.example, its name resolved to 127.0.0.1, sends its name."""
    with guarded_api() as (url, stops), httpx.Client(base_url=url) as client:
        for method, path in (("GET", "/state"), ("GET", "/"), ("POST", "/stop")):
            response = client.request(method, path, headers={"Host": host})
            assert response.status_code == 421, (method, path, response.text)
            assert "is not served here" in response.json()["detail"]
        for path in ("/ws", "/ws/steer"):
            with pytest.raises(InvalidStatus) as refused:
                # the page's own name in the URI (and so in Host), connected to loopback
                sock = socket.create_connection(("127.0.0.1", port_of(url)))
                connect(f"ws://{host or 'x'}{path}", sock=sock, open_timeout=PATIENCE_S).close()
            assert refused.value.response.status_code == 403
        assert stops.messages == []


def test_a_configured_host_name_is_served():
    with guarded_api(allowed_hosts=("robot.lab",)) as (url, _), httpx.Client(base_url=url) as c:
        assert c.get("/state", headers={"Host": "robot.lab:8000"}).status_code == 200
        assert c.get("/state", headers={"Host": "other.lab"}).status_code == 421


@pytest.mark.parametrize("origin", ["https://evil.example", "null", "http://localhost:1"])
def test_a_foreign_origin_cannot_command_nor_read_the_websockets(origin):
    with guarded_api() as (url, stops), httpx.Client(base_url=url) as client:
        headers = {"Origin": origin}
        assert client.post("/stop", headers=headers).status_code == 403
        assert client.post("/target", json=TARGET, headers=headers).status_code == 403
        steer = client.post("/steer", json={"vx": 0.0}, headers=headers)
        assert steer.status_code == 403 and "cross-site" in steer.json()["detail"]
        assert client.get("/state", headers=headers).status_code == 200  # reads stay open
        for path in ("/ws", "/ws/steer"):
            with pytest.raises(InvalidStatus) as refused:
                connect(f"ws://127.0.0.1:{port_of(url)}{path}", origin=origin,
                        open_timeout=PATIENCE_S).close()  # fmt: skip
            assert refused.value.response.status_code == 403
        assert stops.messages == []


def test_the_apis_own_origin_is_served():
    """What the monitor page, loaded from the api itself, sends."""
    with guarded_api() as (url, stops), httpx.Client(base_url=url) as client:
        assert client.post("/stop", headers={"Origin": url}).status_code == 202
        with connect(f"ws://127.0.0.1:{port_of(url)}/ws", origin=url,
                     open_timeout=PATIENCE_S) as socket_:  # fmt: skip
            assert socket_.recv(PATIENCE_S)
        assert wait_until(lambda: len(stops.messages) == 1)


@pytest.mark.parametrize(
    ("content_type", "body"),
    [("application/x-www-form-urlencoded", b"reason=csrf"), ("text/plain", b'{"x": 1}'),
     ("multipart/form-data; boundary=x", b"--x--"), (None, b'{"x": 0.5, "y": 0}'),
     ("text/plain", b"")],
    ids=["form", "text", "multipart", "no type", "text empty"],
)  # fmt: skip
def test_commands_take_json_only(content_type, body):
    """What a cross-site <form> can send (form, multipart, text/plain) is 415 on commands."""
    headers = {} if content_type is None else {"content-type": content_type}
    with guarded_api() as (url, stops), httpx.Client(base_url=url) as client:
        for path in ("/stop", "/target", "/steer"):
            response = client.post(path, content=body, headers=headers)
            assert response.status_code == 415, (path, response.text)
            assert "application/json" in response.json()["detail"]
        assert client.post("/stop").status_code == 202  # no body, no type: the monitor's stop
        assert wait_until(lambda: len(stops.messages) == 1)


# -- timeouts and the connection cap ---------------------------------------------------------
def closed_after_s(sock: socket.socket) -> float:
    """Seconds until the server closes ``sock`` (reads until EOF or reset)."""
    start = time.monotonic()
    sock.settimeout(10.0)  # the figure: closed within 10 s, else socket.timeout fails the test
    try:
        while sock.recv(4096):
            pass
    except ConnectionResetError:
        pass
    return time.monotonic() - start


@pytest.mark.parametrize(
    "sent",
    [b"", b"POST /stop HTTP/1.1\r\nHost: 127.0.0.1\r\n",
     b"POST /target HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
     b"Content-Length: 20\r\n\r\n{\"x\""],
    ids=["half-open", "slow headers", "slow body"],
)  # fmt: skip
def test_a_slow_or_half_open_connection_is_closed(sent):
    with guarded_api() as (url, stops):
        with socket.create_connection(("127.0.0.1", port_of(url))) as sock:
            sock.sendall(sent)
            elapsed = closed_after_s(sock)
        print(f"closed after {elapsed:.2f} s (timeouts of {QUICK.header_timeout_s:g} s)")
        assert stops.messages == []


def test_a_request_sent_in_pieces_is_served_in_order():
    """The head arrives in pieces, the end of it split across two, and the body and a second
    request follow in one send: the doorway hands all of it on in order."""
    body = b'{"x": 0.5, "y": 0.0}'
    head = (
        b"POST /target HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
        b"Content-Length: " + str(len(body)).encode() + b"\r\n\r\n"
    )
    with guarded_api() as (url, _stops):
        with socket.create_connection(("127.0.0.1", port_of(url))) as sock:
            for piece in (head[:10], head[10:-3], head[-3:-1]):
                sock.sendall(piece)
                time.sleep(0.1)
            sock.sendall(head[-1:] + body + b"POST /stop HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
            sock.settimeout(5.0)
            answers = b""
            while answers.count(b"HTTP/1.1 ") < 2:
                answers += sock.recv(4096)
        assert re.findall(rb"HTTP/1\.1 (\d{3})", answers) == [b"202", b"202"]


def test_a_request_head_over_the_limit_is_refused():
    with guarded_api() as (url, stops):
        with socket.create_connection(("127.0.0.1", port_of(url))) as sock:
            sock.sendall(b"POST /stop HTTP/1.1\r\nX-Pad: " + b"a" * 20_000 + b"\r\n\r\n")
            sock.settimeout(5.0)
            answer = sock.recv(4096)
        assert answer.split(b" ", 2)[1].startswith(b"4"), answer
        assert stops.messages == []


def test_an_idle_keep_alive_connection_is_closed():
    with guarded_api() as (url, stops):
        with socket.create_connection(("127.0.0.1", port_of(url))) as sock:
            sock.sendall(b"POST /stop HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
            elapsed = closed_after_s(sock)
        print(f"idle connection closed after {elapsed:.2f} s")
        assert wait_until(lambda: len(stops.messages) == 1)


@contextmanager
def held_connections(port: int, count: int, sent: bytes = b"") -> Iterator[list[socket.socket]]:
    """``count`` connections opened to ``port``, each having sent ``sent``; all closed after."""
    with ExitStack() as stack:
        socks = []
        for _ in range(count):
            sock = stack.enter_context(socket.create_connection(("127.0.0.1", port)))
            if sent:
                sock.sendall(sent)
            socks.append(sock)
        yield socks


def timed_stop(url: str) -> tuple[int, float]:
    """POST /stop on a fresh connection, raw (no client library's set-up in the time):
    the status and the seconds from connect to the status line."""
    start = time.monotonic()
    with socket.create_connection(("127.0.0.1", port_of(url)), timeout=PATIENCE_S) as sock:
        sock.sendall(b"POST /stop HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n")
        answer = sock.recv(64)
    return int(answer.split(b" ", 2)[1]), time.monotonic() - start


def test_stop_answers_with_1000_connections_held():
    """1,000 half-open and slow connections held at once (default limits): /stop answers."""
    with guarded_api(HttpLimits()) as (url, stops):
        port = port_of(url)
        with held_connections(port, 500), held_connections(port, 500, b"GET /state HTTP/1.1\r\n"):
            latencies = []
            for _ in range(5):
                status, latency = timed_stop(url)
                assert status == 202
                latencies.append(latency)
        assert wait_until(lambda: len(stops.messages) == 5)
    print(f"POST /stop with 1000 held connections: max {max(latencies) * 1000:.0f} ms, "
          f"all {[round(s * 1000) for s in latencies]} ms (figure: < 1000 ms)")  # fmt: skip


def test_past_the_cap_the_longest_waiting_connection_makes_room():
    """A cap of 50 and 200 held connections: a stop still gets in, and answers."""
    limits = HttpLimits(max_connections=50)
    with guarded_api(limits) as (url, stops):
        with held_connections(port_of(url), 200) as socks:
            status, latency = timed_stop(url)
            assert status == 202
            alive = 0
            for sock in socks:
                sock.setblocking(False)
                try:
                    alive += sock.recv(1) != b""
                except BlockingIOError:
                    alive += 1  # nothing to read: still open
                except ConnectionResetError:
                    pass
        print(f"stop in {latency * 1000:.0f} ms past the cap; {alive} of 200 held still open")
        assert alive <= limits.max_connections
        assert wait_until(lambda: len(stops.messages) == 1)
