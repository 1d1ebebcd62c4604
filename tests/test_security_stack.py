"""The whole stack on the secured router: every service a separate process with
``ZENOH_CONFIG=secrets/<user>.json5``, the api requiring its token. A target posted with the
token makes the robot walk: the ACL lets all of railstep's real traffic through."""

import os
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from schemas import JOINT_COMMAND_KEY, MILESTONE_KEY, ROBOT_STATE_KEY, Message, RobotState
from services.common.bus import ZenohBus
from services.common.zenoh_config import open_session
from tests.test_bus import PATIENCE_S, free_tcp_endpoint, wait_until
from tests.test_security_zenoh import (
    REPO,
    client_config,
    router_config,
    secrets_dir,  # noqa: F401 (a fixture)
)

TOKEN = "stack-token-0123456789abcdefghij"
SERVICES = {
    # liveliness name: command after `python -m`
    "navigator": ["services.navigator"],
    "pattern-generator": ["services.pattern_generator"],
    "robot": ["services.robot", "--backend", "kinematic", "--speed", "1"],
    "recorder": ["services.recorder", "--no-foxglove"],
    "api": ["services.api", "--require-token"],  # /health expects all five
}


class Latest:
    def __init__(self) -> None:
        self.by_key: dict[str, Message] = {}
        self.lock = threading.Lock()

    def __call__(self, key: str, message: Message) -> None:
        with self.lock:
            self.by_key[key] = message

    def get(self, key: str) -> Message | None:
        with self.lock:
            return self.by_key.get(key)


def healthy(client: httpx.Client) -> bool:
    try:
        return client.get("/health").status_code == 200
    except httpx.TransportError:  # its token is declared before uvicorn listens
        return False


@pytest.fixture
def stack(secrets_dir, tmp_path) -> Iterator[tuple[ZenohBus, int, list]]:  # noqa: F811
    endpoint = free_tcp_endpoint()
    router = open_session(router_config(secrets_dir, endpoint))
    port = int(free_tcp_endpoint().rsplit(":", 1)[1])
    processes: list[tuple[str, subprocess.Popen, Path]] = []
    try:
        for user, module in SERVICES.items():
            extra = ["--port", str(port)] if user == "api" else []
            extra += ["--log-dir", str(tmp_path / "logs")] if user == "recorder" else []
            env = {**os.environ, "ZENOH_CONFIG": str(secrets_dir / f"{user}.json5")}
            env.update(PYTHONUNBUFFERED="1", RAILSTEP_API_TOKEN=TOKEN)
            output = tmp_path / f"{user}.out"
            with output.open("w") as sink:
                process = subprocess.Popen(
                    [sys.executable, "-m", *module, *extra, "--connect", endpoint],
                    cwd=REPO, env=env, stdout=sink, stderr=subprocess.STDOUT,
                )  # fmt: skip
            processes.append((user, process, output))
        with ZenohBus(client_config(secrets_dir, "viewer", endpoint)) as viewer:
            yield viewer, port, processes
    finally:
        for _, process, _ in processes:
            if process.poll() is None:
                process.send_signal(signal.SIGTERM)
        for _, process, _ in processes:
            try:
                process.wait(PATIENCE_S)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        router.close()


def test_a_token_bearing_target_walks_the_robot_through_the_acl(stack):
    viewer, port, processes = stack
    latest = Latest()
    for key in (ROBOT_STATE_KEY, MILESTONE_KEY, JOINT_COMMAND_KEY):
        viewer.subscribe(key, latest)

    def logs() -> str:
        return "\n".join(f"--- {user}\n{out.read_text()[-2000:]}" for user, _, out in processes)

    # five interpreters importing at once: a loaded 2-core machine took over 15 s
    assert viewer.wait_for_services(SERVICES, 4 * PATIENCE_S), logs()
    assert wait_until(lambda: isinstance(latest.get(ROBOT_STATE_KEY), RobotState)), logs()
    start = latest.get(ROBOT_STATE_KEY)
    assert isinstance(start, RobotState)
    with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=PATIENCE_S) as client:
        assert wait_until(lambda: healthy(client)), logs()
        assert client.post("/target", json={"x": 0.6, "y": 0.0}).status_code == 401
        accepted = client.post(
            "/target", json={"x": 0.6, "y": 0.0}, headers={"Authorization": f"Bearer {TOKEN}"}
        )
        assert accepted.status_code == 202, accepted.text

    def walked() -> bool:
        state = latest.get(ROBOT_STATE_KEY)
        return isinstance(state, RobotState) and state.base[0] > start.base[0] + 0.05

    assert wait_until(lambda: latest.get(MILESTONE_KEY) is not None), logs()  # navigator
    assert wait_until(lambda: latest.get(JOINT_COMMAND_KEY) is not None), logs()  # generator
    assert wait_until(walked), logs()  # robot
    for user, process, _ in processes:
        assert process.poll() is None, f"{user} died\n{logs()}"
