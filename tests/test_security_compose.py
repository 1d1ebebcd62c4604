"""deploy/zenoh/docker-compose.secure.yml: a valid override of docker-compose.yml that runs
the router from router.json5 and every service with its own client config, the api with a
token. Validated with `docker-compose config` (no engine needed), as tests/test_compose.py."""

import os
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
DEPLOY = REPO / "deploy" / "zenoh"
MOUNT = "/etc/railstep/zenoh"


def secure_config(env: dict[str, str]) -> subprocess.CompletedProcess:
    tool = shutil.which("docker-compose")
    if tool is None:
        pytest.skip("docker-compose not installed (apt-get install docker-compose)")
    files = [
        "-f",
        str(REPO / "docker-compose.yml"),
        "-f",
        str(DEPLOY / "docker-compose.secure.yml"),
    ]
    return subprocess.run(
        [tool, *files, "config"], capture_output=True, text=True, timeout=60, cwd=REPO, env=env
    )


def test_every_service_gets_its_own_credentials_and_the_api_a_token():
    env = {**os.environ, "RAILSTEP_API_TOKEN": "compose-token"}
    done = secure_config(env)
    assert done.returncode == 0, done.stderr
    services = yaml.safe_load(done.stdout)["services"]
    assert services["zenoh"]["command"] == ["-c", f"{MOUNT}/router.json5"]
    users = {path.stem for path in (DEPLOY / "clients").glob("*.json5")}
    for name, service in services.items():
        mounts = [volume if isinstance(volume, str) else volume.get("target")
                  for volume in service.get("volumes", [])]  # fmt: skip
        assert any(MOUNT in str(mount) for mount in mounts), name
        if name == "zenoh":
            continue
        config = service["environment"]["ZENOH_CONFIG"]
        assert config == f"{MOUNT}/secrets/{name}.json5", name
        assert name in users, f"{name}: no client template deploy/zenoh/clients/{name}.json5"
    assert services["api"]["environment"]["RAILSTEP_API_TOKEN"] == "compose-token"
    assert any("railstep-logs" in str(volume) for volume in services["recorder"]["volumes"])


def test_compose_refuses_to_start_the_api_without_a_token():
    env = {k: v for k, v in os.environ.items() if k != "RAILSTEP_API_TOKEN"}
    done = secure_config(env)
    assert done.returncode != 0
    assert "RAILSTEP_API_TOKEN" in done.stderr
