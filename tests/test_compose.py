"""docker-compose.yml: valid for compose, and consistent with the CLI and the zenoh package.

CI has no Docker engine: the file is validated with `docker-compose config` (Debian's package,
installed by .ci/run), and the topology itself is exercised without Docker by the stack tests.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from importlib.metadata import version
from pathlib import Path

import pytest
import yaml

from operator_cli.cli import SUBCOMMANDS

ROOT = Path(__file__).resolve().parent.parent
COMPOSE = ROOT / "docker-compose.yml"


def compose_config() -> dict:
    tool = shutil.which("docker-compose")
    if tool is None:
        if os.environ.get("CI") == "true":
            pytest.fail("docker-compose is missing: .ci/run must install Debian's docker-compose")
        pytest.skip("docker-compose not installed (apt-get install docker-compose)")
    env = {**os.environ, "RAILSTEP_API_TOKEN": "token-for-the-config-check"}
    result = subprocess.run(
        [tool, "-f", str(COMPOSE), "config"], capture_output=True, text=True, timeout=60, env=env
    )
    assert result.returncode == 0, result.stderr
    return yaml.safe_load(result.stdout)


def test_compose_file_is_valid_and_runs_every_service_through_the_router():
    config = compose_config()
    services = config["services"]
    assert set(services) == {
        "secrets", "zenoh", "robot", "pattern-generator", "navigator", "api", "recorder",
        "foxglove",
    }  # fmt: skip
    for name, service in services.items():
        if name == "secrets":  # a one-shot init step (tests/test_security_compose.py)
            continue
        assert service.get("init") is True and service.get("restart"), name
        if name == "zenoh":
            continue
        command = service["command"]
        assert command[0] in SUBCOMMANDS, f"{name}: railstep has no {command[0]!r} command"
        joined = " ".join(command)
        assert "--mode client" in joined and "--connect tcp/zenoh:7447" in joined, name
        assert "--no-multicast-scouting" in command, name
    assert [port_binding(p) for p in services["api"]["ports"]] == [("127.0.0.1", "8000", "8000")]
    assert services["recorder"]["volumes"], "logs go to a volume"
    # the Foxglove bridge takes commands without a token: published on the host's loopback only
    [foxglove_port] = services["foxglove"]["ports"]
    assert port_binding(foxglove_port) == ("127.0.0.1", "8765", "8765")
    # off loopback the api needs its bearer token, or it refuses to start (and would loop)
    assert services["api"]["environment"]["RAILSTEP_API_TOKEN"]


def port_binding(port: str | dict) -> tuple[str, str, str]:
    """(host ip, published, target) of a rendered port: compose v1 renders one with a host ip
    as "127.0.0.1:8765:8765/tcp", v2 as a mapping."""
    if isinstance(port, str):
        host_ip, published, target = port.split("/")[0].split(":")
        return host_ip, published, target
    return port.get("host_ip", ""), str(port["published"]), str(port["target"])


def test_the_router_image_is_pinned_to_the_python_package_version():
    text = COMPOSE.read_text()
    assert f"eclipse/zenoh:{version('eclipse-zenoh')}" in text
