"""The api's bearer token and rate limits, on a real uvicorn (InMemoryBus) and as a process."""

import logging
import os
import signal
import subprocess
import sys
import threading
import time
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx
import pytest

from services.api import ApiSettings
from services.api import auth as auth_module
from services.api.auth import (
    BearerToken,
    TokenError,
    bearer_of,
    check_token_policy,
    is_loopback_host,
    load_token,
)
from services.api.ratelimit import RateLimit, RateLimiter
from tests.api_harness import FakeClock, Inbox, served_api
from tests.waiting import PATIENCE_S, wait_until

REPO = Path(__file__).resolve().parents[1]
TOKEN = "s3cret-token-for-tests-0123456789"
TARGET = {"x": 0.5, "y": 0.0}


@contextmanager
def api_with(**settings: object) -> Iterator[tuple[httpx.Client, Inbox, FakeClock]]:
    clock = FakeClock()
    settings.setdefault("monotonic", clock)
    with served_api(ApiSettings(**settings)) as served:  # type: ignore[arg-type]
        yield served.client, served.inbox, clock


def bearer(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


# -- the token ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "headers",
    [
        {},
        bearer("wrong"),
        bearer(TOKEN + "x"),
        bearer(TOKEN[:-1]),
        {"Authorization": f"Basic {TOKEN}"},
        {"Authorization": TOKEN},
        {"Authorization": "Bearer"},
    ],
    ids=["none", "wrong", "longer", "shorter", "basic", "no-scheme", "empty"],
)
def test_commands_without_the_right_token_are_401(headers):
    with api_with(api_token=TOKEN) as (client, inbox, _):
        for path, body in (("/target", TARGET), ("/stop", None)):
            response = client.post(path, json=body, headers=headers)
            assert response.status_code == 401, response.text
            assert response.headers["www-authenticate"] == "Bearer"
            assert "bearer token" in response.json()["detail"]
        assert inbox.messages == []  # nothing reached the bus


def test_the_right_token_passes_and_reads_stay_open():
    with api_with(api_token=TOKEN, expected_services=()) as (client, inbox, _):
        assert client.post("/target", json=TARGET, headers=bearer(TOKEN)).status_code == 202
        assert client.post("/stop", headers={"authorization": f"bearer {TOKEN}"}).status_code == 202
        assert wait_until(lambda: len(inbox.messages) == 2)
        assert client.get("/health").status_code == 200
        assert client.get("/state").status_code == 200


def test_without_a_token_configured_commands_are_open():
    with api_with() as (client, _, _):
        assert client.post("/target", json=TARGET).status_code == 202


def test_the_token_never_reaches_the_logs(caplog):
    caplog.set_level(logging.DEBUG)
    settings = ApiSettings(api_token=TOKEN)
    assert TOKEN not in repr(settings) and TOKEN not in repr(BearerToken(TOKEN))
    with api_with(api_token=TOKEN) as (client, _, _):
        client.post("/target", json=TARGET, headers=bearer(TOKEN))
        client.post("/target", json=TARGET, headers=bearer(TOKEN + "-guess"))
        client.post("/stop")
        client.post("/target", json={"x": "nan"}, headers=bearer(TOKEN))
    assert "refused POST /target" in caplog.text  # the refusal is logged...
    assert "wrong bearer token" in caplog.text
    assert TOKEN not in caplog.text  # ...but neither the token nor the guess


def test_the_comparison_is_hmac_compare_digest(monkeypatch):
    calls = []
    real = auth_module.hmac.compare_digest

    def spy(a, b):
        calls.append((len(a), len(b)))
        return real(a, b)

    monkeypatch.setattr(auth_module.hmac, "compare_digest", spy)
    token = BearerToken(TOKEN)
    assert token.matches(TOKEN)
    assert not token.matches("x")
    assert not token.matches(None)
    assert not token.matches("")
    # every comparison ran, on equal-length digests whatever the length presented
    assert calls == [(32, 32)] * 4


@pytest.mark.parametrize(
    ("host", "loopback"),
    [
        ("127.0.0.1", True),
        ("127.8.9.10", True),
        ("localhost", True),
        ("::1", True),
        ("[::1]", True),
        ("0.0.0.0", False),
        ("::", False),
        ("192.168.1.5", False),
        ("example.org", False),
    ],
)
def test_loopback_hosts(host, loopback):
    assert is_loopback_host(host) is loopback


def test_token_policy():
    check_token_policy("127.0.0.1", None, require_token=False)
    check_token_policy("0.0.0.0", TOKEN, require_token=False)
    with pytest.raises(TokenError, match="refusing to serve on 0.0.0.0"):
        check_token_policy("0.0.0.0", None, require_token=False)
    with pytest.raises(TokenError, match="--require-token"):
        check_token_policy("127.0.0.1", None, require_token=True)


def test_token_sources(tmp_path):
    file = tmp_path / "token"
    file.write_text(f"  {TOKEN}  \nsecond line\n")
    env = {auth_module.TOKEN_ENV: "from-env"}
    assert load_token(file, env) == TOKEN  # the file, the explicit choice, wins
    assert load_token(None, env) == "from-env"
    assert load_token(None, {auth_module.TOKEN_ENV: "  "}) is None
    assert load_token(None, {}) is None
    (tmp_path / "empty").write_text("\n\n")
    with pytest.raises(TokenError, match="empty"):
        load_token(tmp_path / "empty", {})
    with pytest.raises(TokenError, match="cannot read"):
        load_token(tmp_path / "missing", {})


@pytest.mark.parametrize(
    ("header", "credentials"),
    [
        (None, None),
        ("", None),
        ("Bearer abc", "abc"),
        ("bearer   abc ", "abc"),
        ("Basic abc", None),
        ("Bearer", None),
    ],
)
def test_bearer_header_parsing(header, credentials):
    assert bearer_of(header) == credentials


# -- rate limits ---------------------------------------------------------------------------
def test_a_target_flood_is_limited_while_stop_and_state_answer():
    limit = RateLimit(rate_per_s=10.0, burst=5)
    with api_with(target_rate=limit, expected_services=()) as (client, inbox, clock):
        codes = [client.post("/target", json=TARGET).status_code for _ in range(20)]
        assert codes == [202] * 5 + [429] * 15  # the clock stands still: only the burst
        refused = client.post("/target", json=TARGET)
        assert refused.headers["retry-after"] == "1"
        assert "too many requests" in refused.json()["detail"]
        assert client.post("/stop").status_code == 202  # a budget of its own
        assert client.get("/state").status_code == 200
        assert client.get("/health").status_code == 200
        clock.now += 0.5  # refills 5 targets
        codes = [client.post("/target", json=TARGET).status_code for _ in range(7)]
        assert Counter(codes) == {202: 5, 429: 2}
        assert wait_until(lambda: len(inbox.messages) == 11)


def test_a_real_flood_of_1000_targets():
    """1,000 targets as fast as four connections go; only the budget is accepted."""
    limit = RateLimit(rate_per_s=20.0, burst=40)
    with api_with(target_rate=limit, monotonic=time.monotonic, expected_services=()) as (
        client,
        _,
        _,
    ):
        url = str(client.base_url)
        codes: Counter[int] = Counter()
        lock = threading.Lock()
        side: list[tuple[int, int]] = []

        def flood(count: int) -> None:
            with httpx.Client(base_url=url, timeout=PATIENCE_S) as own:
                for _ in range(count):
                    status = own.post("/target", json=TARGET).status_code
                    with lock:
                        codes[status] += 1

        threads = [threading.Thread(target=flood, args=(250,)) for _ in range(4)]
        start = time.monotonic()
        for thread in threads:
            thread.start()
        while any(thread.is_alive() for thread in threads):  # stop and state, mid-flood
            side.append((client.post("/stop").status_code, client.get("/state").status_code))
        for thread in threads:
            thread.join()
        elapsed = time.monotonic() - start
    assert sum(codes.values()) == 1000 and set(codes) <= {202, 429}
    allowed = limit.burst + limit.rate_per_s * elapsed
    assert codes[202] <= allowed + 1
    assert codes[429] >= 1000 - allowed - 1
    assert side and all(pair == (202, 200) for pair in side[:50])
    print(f"1000 targets in {elapsed:.2f} s ({1000 / elapsed:.0f}/s): {dict(codes)}")


def test_a_bad_token_flood_neither_fills_the_log_nor_spends_the_real_budget(caplog):
    caplog.set_level(logging.WARNING, logger="railstep.api")
    limits = {"refusal_rate": RateLimit(rate_per_s=1.0, burst=3), "target_rate": RateLimit(1, 2)}
    with api_with(api_token=TOKEN, **limits) as (client, inbox, _):
        codes = [client.post("/target", json=TARGET, headers=bearer("guess")).status_code
                 for _ in range(10)]  # fmt: skip
        assert codes == [401] * 3 + [429] * 7
        assert caplog.text.count("refused POST /target") == 3  # the rest are not logged
        assert [client.post("/target", json=TARGET, headers=bearer(TOKEN)).status_code
                for _ in range(3)] == [202, 202, 429]  # fmt: skip
        assert wait_until(lambda: len(inbox.messages) == 2)


def test_buckets_are_per_client_and_bounded():
    clock = FakeClock()
    limiter = RateLimiter(clock, max_clients=3)
    limit = RateLimit(rate_per_s=1.0, burst=1)
    assert limiter.acquire(("a", "/target"), limit) == 0.0
    assert limiter.acquire(("a", "/target"), limit) == pytest.approx(1.0)
    assert limiter.acquire(("b", "/target"), limit) == 0.0  # another client
    assert limiter.acquire(("a", "/stop"), limit) == 0.0  # another route
    clock.now += 0.25
    assert limiter.acquire(("a", "/target"), limit) == pytest.approx(0.75)
    for client in "cdef":
        limiter.acquire((client, "/target"), limit)
    assert len(limiter._buckets) == 3


@pytest.mark.parametrize(
    "kwargs", [{"rate_per_s": 0, "burst": 1}, {"rate_per_s": 1, "burst": 0},
               {"rate_per_s": float("inf"), "burst": 1}]
)  # fmt: skip
def test_bad_rate_limits_are_refused(kwargs):
    with pytest.raises(ValueError):
        RateLimit(**kwargs)


def test_openapi_declares_auth_and_every_command_answer():
    with api_with() as (client, _, _):
        spec = client.get("/openapi.json").json()
    assert "HTTPBearer" in spec["components"]["securitySchemes"]
    target = spec["paths"]["/target"]["post"]
    stop = spec["paths"]["/stop"]["post"]
    assert {"202", "401", "409", "413", "422", "429", "503"} <= set(target["responses"])
    assert {"202", "401", "413", "429", "503"} <= set(stop["responses"])
    assert target["security"] == [{"HTTPBearer": []}]
    assert "WWW-Authenticate" in target["responses"]["401"]["headers"]
    assert "Retry-After" in stop["responses"]["429"]["headers"]
    assert "security" not in spec["paths"]["/health"]["get"]


# -- the process ---------------------------------------------------------------------------
def api_command(*argv: str) -> list[str]:
    return [sys.executable, "-m", "services.api", "--no-multicast-scouting", *argv]


def clean_env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != auth_module.TOKEN_ENV}
    env.pop("ZENOH_CONFIG", None)
    env.update(extra)
    return env


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (("--host", "0.0.0.0"), "refusing to serve on 0.0.0.0 without a token"),
        (("--host", "192.0.2.1"), "refusing to serve on 192.0.2.1 without a token"),
        (("--require-token",), "--require-token given but no token"),
        (("--token-file", "/nonexistent/token"), "cannot read the token file"),
    ],
)
def test_the_process_refuses_to_start_without_a_needed_token(argv, message):
    done = subprocess.run(
        api_command(*argv), cwd=REPO, env=clean_env(), capture_output=True, text=True,
        timeout=60,
    )  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert message in done.stderr
    assert "starting with" not in done.stderr  # refused before opening anything


def test_the_process_requires_the_token_and_never_logs_it(tmp_path):
    from tests.test_api_zenoh import answers, free_port

    port = free_port()
    log = tmp_path / "api.log"
    listen = f"tcp/127.0.0.1:{free_port()}"
    command = api_command(
        "--port", str(port), "--require-token", "--verbose", "--expect", "api",
        "--mode", "peer", "--listen", listen,  # a peer alone: no router to reach
    )  # fmt: skip
    with log.open("wb") as out:
        process = subprocess.Popen(
            command, cwd=REPO, env=clean_env(RAILSTEP_API_TOKEN=TOKEN), stdout=out,
            stderr=subprocess.STDOUT,
        )  # fmt: skip
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=PATIENCE_S) as client:
            assert wait_until(lambda: answers(client) or process.poll() is not None)
            assert client.post("/target", json=TARGET).status_code == 401
            wrong = client.post("/target", json=TARGET, headers=bearer(TOKEN[::-1]))
            assert wrong.status_code == 401
            assert client.post("/target", json=TARGET, headers=bearer(TOKEN)).status_code == 202
            assert client.post("/stop", headers=bearer(TOKEN)).status_code == 202
            assert client.get("/health").status_code == 200
    finally:
        process.send_signal(signal.SIGTERM)
        process.wait(PATIENCE_S)
    text = log.read_text()
    assert process.returncode == 0, text
    assert "commands need the bearer token" in text and "wrong bearer token" in text
    assert TOKEN not in text and TOKEN[::-1] not in text
