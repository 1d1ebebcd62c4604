"""docker-compose.yml is secured by default: an init service writes the passwords into a volume
before the router starts; the router runs deploy/zenoh/router.json5 (authentication, ACL) and
every service its own client config from that volume; everything is published on the host's
loopback, and deploy/expose.env is the documented override that publishes the router and the
api on every interface. Validated with `docker-compose config` (no engine needed), as
tests/test_compose.py; the files it names are checked to exist and to match the ACL."""

import os
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

from tests.test_compose import port_binding

REPO = Path(__file__).resolve().parents[1]
DEPLOY = REPO / "deploy" / "zenoh"
MOUNT = "/etc/railstep/zenoh"
SECRETS = f"{MOUNT}/secrets"


def compose_config(*flags: str, token: str | None = "compose-token") -> subprocess.CompletedProcess:
    tool = shutil.which("docker-compose")
    if tool is None:
        pytest.skip("docker-compose not installed (apt-get install docker-compose)")
    env = {k: v for k, v in os.environ.items() if k != "RAILSTEP_API_TOKEN"}
    if token is not None:
        env["RAILSTEP_API_TOKEN"] = token
    return subprocess.run(
        [tool, *flags, "-f", str(REPO / "docker-compose.yml"), "config"],
        capture_output=True, text=True, timeout=60, cwd=REPO, env=env,
    )  # fmt: skip


def services_of(done: subprocess.CompletedProcess) -> dict:
    assert done.returncode == 0, done.stderr
    return yaml.safe_load(done.stdout)["services"]


def volume_targets(service: dict) -> dict[str, str]:
    """target -> source of a rendered service's volumes (compose v1 renders "src:dst:mode")."""
    found = {}
    for volume in service.get("volumes", []):
        if isinstance(volume, str):
            source, target = volume.split(":")[:2]
        else:
            source, target = volume.get("source", ""), volume["target"]
        found[target] = source
    return found


def test_the_secrets_are_made_first_and_every_service_gets_its_own():
    services = services_of(compose_config())
    users = {path.stem for path in (DEPLOY / "clients").glob("*.json5")}
    init = services["secrets"]
    assert init["entrypoint"][-1].endswith("deploy/zenoh/make_secrets.py")
    assert "--keep" in init["command"]  # a restart keeps the passwords
    assert volume_targets(init)["/secrets"] == "railstep-secrets"
    router = services["zenoh"]
    assert router["command"] == ["-c", f"{MOUNT}/router.json5"]
    assert router["depends_on"]["secrets"]["condition"] == "service_completed_successfully"
    assert volume_targets(router)[SECRETS] == "railstep-secrets"
    assert Path(volume_targets(router)[f"{MOUNT}/router.json5"]) == DEPLOY / "router.json5"
    assert router["healthcheck"]["test"]
    for name, service in services.items():
        if name in ("secrets", "zenoh"):
            continue
        assert service["environment"]["ZENOH_CONFIG"] == f"{SECRETS}/{name}.json5", name
        assert name in users, f"{name}: no client template deploy/zenoh/clients/{name}.json5"
        assert volume_targets(service)[SECRETS] == "railstep-secrets", name
        assert service["depends_on"]["zenoh"]["condition"] == "service_healthy", name
    assert "/health" in " ".join(services["api"]["healthcheck"]["test"])
    assert services["api"]["environment"]["RAILSTEP_API_TOKEN"] == "compose-token"


def test_everything_is_published_on_loopback_unless_the_expose_override_is_given():
    published = {
        name: [port_binding(port) for port in service.get("ports", [])]
        for name, service in services_of(compose_config()).items()
    }
    assert published["zenoh"] == [("127.0.0.1", "7447", "7447")]
    assert published["api"] == [("127.0.0.1", "8000", "8000")]
    assert all(host == "127.0.0.1" for ports in published.values() for host, _, _ in ports)
    exposed = services_of(compose_config("--env-file", str(REPO / "deploy" / "expose.env")))
    assert [port_binding(p) for p in exposed["api"]["ports"]] == [("0.0.0.0", "8000", "8000")]
    assert [port_binding(p) for p in exposed["zenoh"]["ports"]] == [("0.0.0.0", "7447", "7447")]
    # the bridge takes commands without a token: never exposed
    assert [port_binding(p) for p in exposed["foxglove"]["ports"]] == [
        ("127.0.0.1", "8765", "8765")
    ]


def test_compose_refuses_to_start_the_api_without_a_token():
    done = compose_config(token=None)
    assert done.returncode != 0
    assert "RAILSTEP_API_TOKEN" in done.stderr


def test_make_secrets_keep_leaves_existing_passwords_and_succeeds(tmp_path):
    import sys

    out = tmp_path / "secrets"
    script = [sys.executable, str(DEPLOY / "make_secrets.py"), "--out", str(out)]
    assert subprocess.run(script, capture_output=True, timeout=60).returncode == 0
    before = (out / "credentials.txt").read_text()
    again = subprocess.run([*script, "--keep"], capture_output=True, text=True, timeout=60)
    assert again.returncode == 0, again.stderr
    assert (out / "credentials.txt").read_text() == before
