"""`railstep up` as shipped is secured: started here with ``--state-dir`` a tmp dir (its
credentials made there on first start), real zenoh on loopback, every service its own process.

An uncredentialed or wrongly credentialed session cannot open; a credentialed service putting
a key it does not own delivers nothing and the robot does not move; every socket the stack
listens on is on loopback; 100 malformed and 20 oversized messages leave every service alive,
cost a few log lines and no memory. Passwords are in mode-0600 files, on no command line.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from robot_sim import model
from schemas import (
    JOINT_COMMAND_KEY,
    RESPAWN_KEY,
    ROBOT_STATE_KEY,
    TARGET_KEY,
    JointCommand,
    LogRecord,
    RobotState,
    Target,
)
from schemas.registry import encode
from services.common.bus import ZenohBus
from services.common.zenoh_config import build_zenoh_config, read_credentials, with_credentials
from tests.api_harness import robot_state as robot_state_message
from tests.processes import memory_kib, up_children
from tests.test_bus import free_tcp_endpoint, wait_until
from tests.test_security_zenoh import REFUSED_TIMEOUT_MS, Samples, insert

REPO = Path(__file__).resolve().parents[1]
PATIENCE_S = 60.0  # wall s: a safety net for a loaded machine, not a performance claim
SPEED = 2.0
# The stack's processes, by the name in their command line.
STACK = ("router", "recorder", "robot", "pattern-generator", "navigator", "foxglove", "api")
MALFORMED = 100
OVERSIZED = 20
OVERSIZED_BYTES = 2 << 20  # twice the 1 MiB every session and the router accept
# Rejections logged for the whole flood, all services together: one line per subscriber of the
# key, a summary line each if the flood outlasts the 10 s period (it does not here).
MAX_REJECTION_LINES = 8
FLOODS = 4  # the flood in rounds: memory measured after each
# private memory (RssAnon): interpreter noise on the first flood, not the 130 MB of the issue;
# then flat
MAX_RSS_GROWTH_KIB = 16 * 1024
FLAT_KIB = 4 * 1024  # over the floods after the first
# Shared memory (RssShmem): zenoh puts a message over 3 KiB in its sender's shared-memory pool
# (16 MiB, transport/shared_memory), and a local receiver maps that pool once; the router maps
# the flooding client's, in the first or second round. One pool, never more.
MAX_SHARED_GROWTH_KIB = 20 * 1024


class Up:
    """`railstep up --state-dir <tmp>`, its children found from /proc."""

    def __init__(self, tmp: Path) -> None:
        self.router = free_tcp_endpoint()
        self.port = int(free_tcp_endpoint().rsplit(":", 1)[1])
        self.foxglove_port = int(free_tcp_endpoint().rsplit(":", 1)[1])
        self.state_dir = tmp / "state"
        self.output = tmp / "up.out"
        argv = [
            sys.executable, "-m", "operator_cli.cli", "up", "--speed", str(SPEED),
            "--router", self.router, "--port", str(self.port),
            "--foxglove-port", str(self.foxglove_port), "--log-dir", str(tmp / "logs"),
            "--state-dir", str(self.state_dir),
        ]  # fmt: skip
        with self.output.open("w") as sink:
            self.process = subprocess.Popen(
                argv, cwd=REPO, stdout=sink, stderr=subprocess.STDOUT,
                env={**os.environ, "PYTHONUNBUFFERED": "1"},
            )  # fmt: skip

    def text(self) -> str:
        return self.output.read_text()[-4000:]

    def http(self, path: str) -> tuple[int, dict]:
        url = f"http://127.0.0.1:{self.port}{path}"
        try:
            with urllib.request.urlopen(url, timeout=5) as response:
                return response.status, json.loads(response.read())
        except urllib.error.HTTPError as error:
            return error.code, {}

    def healthy(self) -> bool:
        try:
            return self.http("/health")[0] == 200
        except OSError:
            return False

    def children(self) -> dict[str, int]:
        """Stack process name -> pid, from the command lines of up's children."""
        return up_children(self.process.pid)

    def session_config(self, user: str | None, timeout_ms: int | None = None) -> zenoh.Config:
        """A client of the stack's router, as ``user`` (None: no credentials)."""
        config = build_zenoh_config(mode="client", connect=[self.router], multicast_scouting=False)
        if user is not None:
            with_credentials(config, user, self.state_dir)
        if timeout_ms is not None:
            insert(config, "connect/timeout_ms", timeout_ms)
        return config

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


@pytest.fixture(scope="module")
def up(tmp_path_factory) -> Iterator[Up]:
    stack = Up(tmp_path_factory.mktemp("secure-up"))
    try:
        assert wait_until(stack.healthy, PATIENCE_S), stack.text()
        assert wait_until(lambda: set(stack.children()) == set(STACK), PATIENCE_S), stack.text()
        yield stack
    finally:
        stack.stop()


@pytest.fixture(scope="module")
def viewer(up) -> Iterator[zenoh.Session]:
    session = zenoh.open(up.session_config("viewer"))
    yield session
    session.close()


def test_credentials_are_made_private_outside_the_repo_and_on_no_command_line(up):
    secrets = up.state_dir / "zenoh"
    assert secrets.stat().st_mode & 0o077 == 0
    passwords = read_credentials(secrets / "credentials.txt")
    assert {"robot", "api", "operator", "pattern-generator", "replay"} <= set(passwords)
    for path in secrets.iterdir():
        assert path.stat().st_mode & 0o077 == 0, path
    command_lines = b"".join(
        Path(f"/proc/{pid}/cmdline").read_bytes() for pid in up.children().values()
    )
    assert all(password.encode() not in command_lines for password in passwords.values())
    assert all(password not in up.text() for password in passwords.values())


@pytest.mark.parametrize("credentials", ["none", "wrong-password", "unknown-user"])
def test_a_session_without_valid_credentials_cannot_open(up, credentials):
    config = up.session_config(None, timeout_ms=REFUSED_TIMEOUT_MS)
    if credentials != "none":
        user = "api" if credentials == "wrong-password" else "intruder"
        insert(config, "transport/auth/usrpwd", {"user": user, "password": "guessed"})
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        zenoh.open(config)


def robot_state(up: Up) -> dict:
    return up.http("/state")[1]


def test_a_service_putting_keys_it_does_not_own_delivers_nothing_and_the_robot_stays(up, viewer):
    """The api puts joint commands that would fold the legs, the navigator puts a target; each
    then a marker on its own log key on the same session (in order, one link): once both
    markers are heard, anything forbidden put before them would have been too."""
    samples = Samples()
    listener = viewer.declare_subscriber("railstep/**", samples)
    before = robot_state(up)
    assert before["mode"] == "standing", before
    folded = JointCommand(
        t=1e6, names=model.JOINT_NAMES, positions=(1.5,) * len(model.JOINT_NAMES), seq=10**9
    )
    far = Target(t=1e6, x=5.0, y=5.0, source="intruder")
    api = zenoh.open(up.session_config("api"))
    navigator = zenoh.open(up.session_config("navigator"))
    try:
        for session, key, payload in (
            (api, JOINT_COMMAND_KEY, encode(folded)),
            (navigator, TARGET_KEY, encode(far)),
        ):
            for _ in range(200):
                session.put(key, payload)
        api.put("railstep/log/api", b"api-marker")
        navigator.put("railstep/log/navigator", b"navigator-marker")
        assert samples.wait_for(
            lambda items: {b"api-marker", b"navigator-marker"} <= {p for _, p in items}
        )
        time.sleep(2.0)  # the robot's time to act on anything that did get through
    finally:
        api.close()
        navigator.close()
        listener.undeclare()
    forbidden = {encode(folded), encode(far)}
    assert forbidden.isdisjoint(samples.payloads())
    after = robot_state(up)
    assert after["step"] == before["step"] and after["mode"] == "standing", (before, after)
    assert after["target"] == before["target"], after  # the api never heard that target
    moved = max(abs(a - b) for a, b in zip(after["base"][:2], before["base"][:2], strict=True))
    assert moved < 0.01, (before["base"], after["base"])
    # the real streams still flow: the robot's own state reaches the viewer
    assert any(key == ROBOT_STATE_KEY for key, _ in samples.items)


def listening_sockets(pids: list[int]) -> list[tuple[str, str, int]]:
    """(protocol, local address, port) of every TCP socket listening and every UDP socket
    bound, held by one of ``pids`` (from /proc/<pid>/fd and /proc/net/*)."""
    inodes: set[str] = set()
    for pid in pids:
        for fd in Path(f"/proc/{pid}/fd").iterdir():
            try:
                target = os.readlink(fd)
            except OSError:
                continue
            if target.startswith("socket:["):
                inodes.add(target[len("socket:[") : -1])
    found = []
    for protocol in ("tcp", "tcp6", "udp", "udp6"):
        for line in Path(f"/proc/net/{protocol}").read_text().splitlines()[1:]:
            fields = line.split()
            local, state, inode = fields[1], fields[3], fields[9]
            listening = state == "0A" if protocol.startswith("tcp") else state == "07"
            if inode in inodes and listening:
                address, port = local.split(":")
                found.append((protocol, decode_address(address), int(port, 16)))
    return found


def decode_address(hex_address: str) -> str:
    """/proc/net's little-endian hex address as text ("127.0.0.1", "::1", ...)."""
    import ipaddress

    raw = bytes.fromhex(hex_address)
    if len(raw) == 4:
        return str(ipaddress.IPv4Address(raw[::-1]))
    words = b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4))
    address = ipaddress.IPv6Address(words)
    return str(address.ipv4_mapped or address)


def test_every_socket_the_stack_listens_on_is_on_loopback(up):
    pids = [up.process.pid, *up.children().values()]
    sockets = listening_sockets(pids)
    print("listening:", sorted(sockets))
    ports = {port for protocol, _, port in sockets if protocol.startswith("tcp")}
    router_port = int(up.router.rsplit(":", 1)[1])
    assert {router_port, up.port, up.foxglove_port} <= ports, sockets
    off_loopback = [s for s in sockets if s[1] not in ("127.0.0.1", "::1")]
    assert off_loopback == [], off_loopback


def test_malformed_and_oversized_messages_cost_a_few_log_lines_and_no_memory(up, viewer):
    """The operator's session (it may put targets) floods the target key; the viewer counts
    the rejections the services log on railstep/log/* (what the recorder records too)."""
    logs = Samples()
    listener = viewer.declare_subscriber("railstep/log/**", logs)
    pids = up.children()
    rss: list[dict[str, tuple[int, int]]] = []
    # a foreign client's session: without railstep's own size filter, the router's must act
    operator = zenoh.open(insert(up.session_config("operator"), "low_pass_filter", []))
    try:
        for flood in range(FLOODS):
            rss.append({name: memory_kib(pid) for name, pid in pids.items()})
            for i in range(MALFORMED // FLOODS):
                operator.put(TARGET_KEY, b'{"t": 1, "x": "left", "y": %d}' % i)
            for _ in range(OVERSIZED // FLOODS):
                operator.put(TARGET_KEY, b"[" + b"0," * (OVERSIZED_BYTES // 2) + b"0]")
            done = encode(LogRecord(t=1.0, level="info", service="operator", message=f"{flood}"))
            operator.put("railstep/log/operator", done)
            assert logs.wait_for(lambda items, done=done: any(p == done for _, p in items))
            time.sleep(2.0)  # the services' log lines trail the flood
        rss.append({name: memory_kib(pid) for name, pid in pids.items()})
        # a valid target still gets through and is taken
        here = robot_state(up)
        goal = Target(t=1.0, x=here["base"][0], y=here["base"][1], source="operator")
        assert wait_until(
            lambda: operator.put(TARGET_KEY, encode(goal)) or robot_state(up)["target"], PATIENCE_S
        )
    finally:
        operator.close()
        listener.undeclare()
    lines = [p for _, p in logs.items if b"dropped message on" in p]
    print(f"{MALFORMED} malformed + {OVERSIZED} oversized: {len(lines)} log lines")
    for name in pids:
        private, shared = ([r[name][i] for r in rss] for i in (0, 1))
        print(f"  {name}: KiB before and after each flood: private {private}, shared {shared}")
    assert 1 <= len(lines) <= MAX_REJECTION_LINES, [line[:200] for line in lines]
    assert up.children() == pids, "a service died or was restarted"
    assert up.healthy()
    for name in pids:
        private, shared = ([r[name][i] for r in rss] for i in (0, 1))
        assert private[1] - private[0] < MAX_RSS_GROWTH_KIB, (name, private)
        assert private[-1] - private[1] < FLAT_KIB, (name, private)
        assert shared[-1] - shared[0] < MAX_SHARED_GROWTH_KIB, (name, shared)


def test_a_respawning_robot_gets_its_last_state_from_the_latches_and_no_fake_one(up):
    """The api and the recorder latch the robot's view, RESPAWN_KEY (a robot that restarts asks them
    where it was); the navigator may not answer for it, so its fake pose never arrives."""
    fake = robot_state_message((4.0, 0.0, 0.8, 0.0, 0.0, 0.0)).model_copy(update={"t": 1e9})
    with (
        ZenohBus(up.session_config("navigator")) as navigator,
        ZenohBus(up.session_config("robot")) as robot,
    ):
        impostor = navigator.latch(RESPAWN_KEY)
        navigator.publish(RESPAWN_KEY, fake)  # dropped by the router; heard locally
        try:
            assert wait_until(lambda: robot.get_latest(RESPAWN_KEY, 1.0) is not None)
            latest = robot.get_latest(RESPAWN_KEY, 2.0)
        finally:
            impostor.close()
    assert isinstance(latest, RobotState) and latest.t < fake.t, latest
    assert abs(latest.base[0] - up.http("/state")[1]["base"][0]) < 0.05
