"""`python -m services.api` as a real process on zenoh (loopback, no scouting): HTTP in,
zenoh out, clean exit on SIGTERM/SIGINT."""

import argparse
import math
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from schemas import ROBOT_VIEW_KEY, STOP_KEY, TARGET_KEY, StopCommand, Target
from services.api import DEFAULT_EXPECTED_SERVICES
from services.api.service import add_arguments, settings_from_args
from services.common.bus import ZenohBus
from services.common.zenoh_config import build_zenoh_config
from tests.api_harness import Inbox, robot_state
from tests.waiting import PATIENCE_S, wait_until

REPO = Path(__file__).resolve().parents[1]
# The spec's bound for a stop: uvicorn's graceful shutdown plus closing the zenoh session.
EXIT_WITHIN_S = 2.0


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.fixture
def test_bus() -> Iterator[tuple[ZenohBus, str]]:
    """The test's zenoh peer, listening on a loopback port the api connects to."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    config = build_zenoh_config(mode="peer", listen=[endpoint], multicast_scouting=False)
    with ZenohBus(config) as bus:
        yield bus, endpoint


def start_api(endpoint: str, port: int, log: Path) -> subprocess.Popen:
    command = [
        sys.executable, "-m", "services.api",
        "--port", str(port),
        "--mode", "client", "--connect", endpoint, "--no-multicast-scouting",
        "--expect", "api", "robot",
    ]  # fmt: skip
    with log.open("wb") as out:
        return subprocess.Popen(command, cwd=REPO, stdout=out, stderr=subprocess.STDOUT)


def answers(client: httpx.Client) -> bool:
    try:
        client.get("/health")
    except httpx.TransportError:
        return False
    return True


@pytest.mark.parametrize("stop_signal", [signal.SIGTERM, signal.SIGINT], ids=["TERM", "INT"])
def test_api_process_over_zenoh(test_bus, tmp_path, stop_signal):
    bus, endpoint = test_bus
    inbox = Inbox()
    bus.subscribe(TARGET_KEY, inbox)
    bus.subscribe(STOP_KEY, inbox)
    port = free_port()
    log = tmp_path / "api.log"
    process = start_api(endpoint, port, log)
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=PATIENCE_S) as client:
            assert bus.wait_for_services(["api"], PATIENCE_S), log.read_text()
            assert wait_until(lambda: answers(client)), log.read_text()

            health = client.get("/health")
            assert health.status_code == 503
            assert health.json()["missing"] == ["robot"]
            with bus.declare_liveliness("robot"):
                assert wait_until(lambda: client.get("/health").status_code == 200)

            response = client.post("/target", json={"x": 1.0, "y": 2.0, "theta": 0.5})
            assert response.status_code == 202, response.text
            assert wait_until(lambda: bool(inbox.of(Target))), "no Target on zenoh"
            [target] = inbox.of(Target)
            assert (target.x, target.y, target.theta) == (1.0, 2.0, 0.5)
            assert (target.frame, target.source) == ("world", "api")

            bus.publish(ROBOT_VIEW_KEY, robot_state((1.0, 0.0, 0.8, 0.0, 0.0, math.pi / 2)))
            assert wait_until(lambda: client.get("/state").json()["base"] is not None)
            response = client.post("/target", json={"x": 2.0, "y": 0.0, "frame": "robot"})
            assert response.status_code == 202, response.text
            assert wait_until(lambda: len(inbox.of(Target)) == 2)
            relative = inbox.of(Target)[1]
            assert (relative.x, relative.y) == pytest.approx((1.0, 2.0))
            assert relative.theta == pytest.approx(math.pi / 2)

            assert client.post("/stop").status_code == 202
            assert wait_until(lambda: bool(inbox.of(StopCommand))), "no StopCommand on zenoh"

        process.send_signal(stop_signal)
        started = time.monotonic()
        code = process.wait(timeout=EXIT_WITHIN_S)
        elapsed = time.monotonic() - started
        print(f"api exited {code} {elapsed:.3f} s after {stop_signal.name}")
        assert code == 0, log.read_text()
        assert bus.wait_for_services_gone(["api"], PATIENCE_S)
        assert "Traceback" not in log.read_text()
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()


def test_api_process_exits_1_when_its_port_is_taken(tmp_path):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        # A peer: a client would wait for its router before the port mattered.
        command = [
            sys.executable, "-m", "services.api", "--port", str(port), "--mode", "peer",
            "--no-multicast-scouting", "--listen", "tcp/127.0.0.1:0",
        ]  # fmt: skip
        result = subprocess.run(command, cwd=REPO, capture_output=True, text=True, timeout=60)
    assert result.returncode == 1, result.stderr
    assert "address already in use" in result.stderr
    assert "Traceback" not in result.stderr


def parse(*argv: str):
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    return parser.parse_args(argv)


def test_flags_and_their_defaults():
    args = parse()
    assert (args.host, args.port) == ("127.0.0.1", 8000)
    settings = settings_from_args(args)
    assert settings.workspace_radius_m == 10.0
    assert settings.expected_services == DEFAULT_EXPECTED_SERVICES
    assert settings.max_body_bytes == 64 * 1024
    custom = settings_from_args(parse("--workspace-radius", "2.5", "--expect", "robot", "api"))
    assert (custom.workspace_radius_m, custom.expected_services) == (2.5, ("robot", "api"))
    assert settings_from_args(parse("--expect")).expected_services == ()


@pytest.mark.parametrize(
    "argv",
    [
        ("--port", "70000"),
        ("--port", "http"),
        ("--workspace-radius", "0"),
        ("--workspace-radius", "nan"),
        ("--workspace-radius", "inf"),
        ("--expect", "robot/arm"),
        ("--expect", "*"),
    ],
)
def test_bad_flags_are_refused(argv, capsys):
    with pytest.raises(SystemExit) as exit_:
        parse(*argv)
    assert exit_.value.code == 2
    assert "error" in capsys.readouterr().err
