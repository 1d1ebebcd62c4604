"""The product as users meet it: `railstep up` headless at 4x, real Zenoh on loopback, real
PyBullet, real uvicorn; driven over REST and watched over Zenoh.

One stack serves the whole module (starting it costs seconds); each test starts from the
robot standing where the previous test left it.
"""

from __future__ import annotations

import http.client
import itertools
import json
import math
import os
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Sequence
from pathlib import Path

import pytest

from schemas import (
    HEARTBEAT_KEY,
    HEARTBEAT_TIMEOUT_S,
    MILESTONE_KEY,
    ROBOT_STATE_KEY,
    STEP_PERIOD_S,
    Heartbeat,
)
from schemas.rates import JOINT_STATE_PERIOD_S
from services.common.bus import ZenohBus
from services.common.zenoh_config import build_zenoh_config, with_credentials
from tests.processes import up_children, up_spares
from tests.test_api import BAD_TARGETS
from tests.test_bus import Inbox, free_tcp_endpoint

SPEED = 4.0
PATIENCE_S = 60.0  # wall s: a safety net, not a performance claim
SERVICES = ("router", "recorder", "robot", "pattern-generator", "navigator", "api", "foxglove")


class Stack:
    """``railstep up`` in its own state directory: secured (credentials made there, the
    router's ACL) unless ``insecure``; ``up_args``: more of up's flags (e.g. --command-lag).
    ``spares``: up's warm spares as a user gets them; off unless a test restarts services (a
    long-lived stack's seven spares cost ~5 s of CPU, taken from the tests beside them)."""

    def __init__(
        self,
        tmp: Path,
        speed: float = SPEED,
        insecure: bool = False,
        up_args: Sequence[str] = (),
        spares: bool = False,
    ) -> None:
        self.router = free_tcp_endpoint()
        self.port = int(free_tcp_endpoint().rsplit(":", 1)[1])
        self.foxglove_port = int(free_tcp_endpoint().rsplit(":", 1)[1])
        self.url = f"http://127.0.0.1:{self.port}"
        self.log_dir = tmp / "logs"
        # the state directory: the credentials (secured) and the control link's socket
        self.state_dir = tmp / "state"
        self.secured = not insecure
        security = ["--state-dir", str(self.state_dir)] + (["--insecure"] if insecure else [])
        self.process = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "operator_cli.cli",
                "up",
                "--speed",
                str(speed),
                "--port",
                str(self.port),
                "--router",
                self.router,
                "--log-dir",
                str(self.log_dir),
                "--foxglove-port",
                str(self.foxglove_port),
                *security,
                *([] if spares else ["--no-spares"]),
                *up_args,
            ],
            stdout=subprocess.PIPE,
            stderr=(tmp / "up.err").open("w"),
            text=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
        self.bus = None

    def bus_config(self, user: str = "operator"):
        """A client of the stack's router, as bus user ``user`` (the operator's rights: its
        heartbeats, targets and stops) on a secured stack."""
        config = build_zenoh_config(mode="client", connect=[self.router], multicast_scouting=False)
        if self.secured:
            with_credentials(config, user, self.state_dir)
        return config

    def request(
        self,
        method: str,
        path: str,
        body: bytes | None = None,
        headers: dict[str, str] | None = None,
    ) -> tuple[int, dict]:
        request = urllib.request.Request(
            self.url + path, data=body, method=method, headers=headers or {}
        )
        try:
            with urllib.request.urlopen(request, timeout=5) as response:
                return response.status, json.loads(response.read() or b"null")
        except urllib.error.HTTPError as error:
            return error.code, json.loads(error.read() or b"null")

    def post(self, path: str, payload: dict | None = None) -> tuple[int, dict]:
        body = json.dumps(payload or {}).encode()
        return self.request("POST", path, body, {"content-type": "application/json"})

    def state(self) -> dict:
        return self.request("GET", "/state")[1]

    def wait(self, condition, timeout: float = PATIENCE_S):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            value = condition()
            if value:
                return value
            time.sleep(0.05)
        raise AssertionError(f"timed out; last state {self.state()}")

    def wait_healthy(self) -> None:
        def healthy():
            try:
                return self.request("GET", "/health")[0] == 200
            except (urllib.error.URLError, OSError):
                return False

        self.wait(healthy)

    def children(self) -> dict[str, int]:
        """name -> pid of every service `up` started (from /proc, whatever `up` says)."""
        return up_children(self.process.pid)

    def spares(self) -> dict[str, int]:
        """name -> pid of every warm spare of `up` waiting (from /proc)."""
        return up_spares(self.process.pid)

    def stop(self) -> float:
        started = time.monotonic()
        self.process.send_signal(signal.SIGINT)
        self.process.wait(timeout=20)
        return time.monotonic() - started


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    stack = Stack(tmp_path_factory.mktemp("stack"), spares=True)
    try:
        stack.wait_healthy()
        stack.bus = ZenohBus(stack.bus_config())
        yield stack
    finally:
        if stack.bus is not None:
            stack.bus.close()
        if stack.process.poll() is None:
            stack.stop()


SETTLED_S = 1.0  # wall s standing on the same step: not a pause between two steps


def standing_still(stack: Stack):
    seen: dict = {}

    def check():
        s = stack.state()
        # "since" unset: the first look (a robot standing at step None matched the empty dict)
        if s["mode"] != "standing" or "since" not in seen or s["step"] != seen["step"]:
            seen.update(step=s["step"] if s["mode"] == "standing" else None, since=time.monotonic())
            return None
        return s if time.monotonic() - seen["since"] >= SETTLED_S else None

    return check


def pose_error(state: dict, x: float, y: float, theta: float) -> tuple[float, float]:
    bx, by, _, _, _, yaw = state["base"]
    dyaw = math.remainder(yaw - theta, math.tau)
    return math.hypot(bx - x, by - y), abs(dyaw)


def test_a_rest_target_is_walked_to_by_separate_processes(stack):
    pids = stack.children()
    assert set(pids) == set(SERVICES), pids
    assert len(set(pids.values())) == len(SERVICES)  # every service its own OS process
    status, accepted = stack.post("/target", {"x": 0.3, "y": 0.0, "theta": 1.57})
    assert status == 202 and accepted["frame"] == "world"
    stack.wait(lambda: stack.state()["mode"] == "walking")
    final = stack.wait(standing_still(stack))
    distance, yaw = pose_error(final, 0.3, 0.0, 1.57)
    assert distance <= 0.03 and yaw <= math.radians(5), final
    assert stack.request("GET", "/health")[0] == 200


def test_a_relative_target_then_stop_mid_walk_stands_within_one_step(stack):
    start = stack.state()
    status, accepted = stack.post("/target", {"x": 0.6, "y": 0.0, "theta": 0.0, "frame": "robot"})
    bx, by, _, _, _, yaw = start["base"]
    assert status == 202
    # the api used its own latest state, a few ms after ours: the standing body sways by mm
    assert accepted["x"] == pytest.approx(bx + 0.6 * math.cos(yaw), abs=5e-3)
    assert accepted["y"] == pytest.approx(by + 0.6 * math.sin(yaw), abs=5e-3)
    stack.wait(lambda: stack.state()["step"] >= start["step"] + 2)
    at_stop = stack.state()["step"]
    assert stack.post("/stop")[0] == 202
    final = stack.wait(standing_still(stack))
    # the step in progress ends, and the next one if it was already locked in (0.4 s before)
    assert final["step"] - at_stop <= 2, (at_stop, final["step"])
    assert pose_error(final, accepted["x"], accepted["y"], accepted["theta"])[0] > 0.1


def test_a_target_changed_mid_walk_steers_the_next_unstarted_step(stack):
    milestones = Inbox()
    stack.bus.subscribe(MILESTONE_KEY, milestones)
    start = stack.state()
    bx, by, *_ = start["base"]
    stack.post("/target", {"x": bx + 0.8, "y": by, "theta": 0.0})
    stack.wait(lambda: stack.state()["step"] >= start["step"] + 2)
    changed_at = stack.state()["step"]
    new = (bx + 0.1, by + 0.3, 0.0)
    stack.post("/target", {"x": new[0], "y": new[1], "theta": new[2]})
    steered = milestones.wait_for(
        lambda items: any(m.target == pytest.approx(new) and m.swing for _, m in items)
    )
    assert steered
    first = next(m for _, m in milestones.items if m.target == pytest.approx(new))
    assert first.i <= changed_at + 2  # the next step that had not started
    final = stack.wait(standing_still(stack))
    assert pose_error(final, *new)[0] <= 0.03, (final, new)


def test_bad_input_against_the_running_server_is_never_a_500(stack):
    for name, body, headers, words in BAD_TARGETS:
        connection = http.client.HTTPConnection("127.0.0.1", stack.port, timeout=5)
        connection.request("POST", "/target", body=body, headers=headers)  # no added headers
        response = connection.getresponse()
        status, answer = response.status, json.loads(response.read() or b"null")
        connection.close()
        assert status in (413, 422), (name, status, answer)
        text = json.dumps(answer)
        assert all(word in text for word in words), (name, answer)


def test_a_navigator_killed_mid_walk_is_restarted_and_the_walk_goes_on_unasked(stack):
    """The target is posted once: the new navigator, `up`'s warm spare, reads the goal memory
    the old one left on the latched railstep/navigator/goal."""
    start = stack.state()
    bx, by, *_ = start["base"]
    goal = (bx - 0.5, by + 0.2, 0.3)
    stack.post("/target", {"x": goal[0], "y": goal[1], "theta": goal[2]})
    stack.wait(lambda: "navigator" in stack.spares())  # its warm spare, imported, waiting
    spare = stack.spares()["navigator"]
    stack.wait(lambda: stack.state()["step"] >= start["step"] + 1)
    old = stack.children()["navigator"]
    os.kill(old, signal.SIGKILL)
    stack.wait(lambda: stack.children().get("navigator") not in (None, old))
    assert stack.children()["navigator"] == spare  # no new interpreter: the spare serves
    stack.wait(lambda: stack.state()["services"]["navigator"])
    # the robot may have stood while no navigator answered, or walked on without a pause (the
    # spare serves within a tick or two): standing still counts once it is at the goal
    stack.wait(lambda: pose_error(stack.state(), *goal)[0] <= 0.03)
    final = stack.wait(standing_still(stack))
    distance, yaw_error = pose_error(final, *goal)
    assert distance <= 0.03 and yaw_error <= 0.05, final
    assert final["mode"] != "fallen"


def test_losing_the_operator_heartbeat_stands_the_robot_within_one_step(stack, record_property):
    start = stack.state()
    bx, by, *_ = start["base"]
    for seq in range(5):
        stack.bus.publish(HEARTBEAT_KEY, Heartbeat(t=time.time(), source="test", seq=seq))
        time.sleep(0.1)
    stack.post("/target", {"x": bx + 1.0, "y": by, "theta": 0.0})
    seq = 5
    while stack.state()["step"] < start["step"] + 2:
        stack.bus.publish(HEARTBEAT_KEY, Heartbeat(t=time.time(), source="test", seq=seq))
        seq += 1
        time.sleep(0.1)
    cut = stack.state()
    final = stack.wait(standing_still(stack))
    # The dead-man waits 0.5 s of the operator's (wall) clock: at SPEED x that is this many
    # steps of the robot; then the step in progress ends (and the next, if already locked in).
    during_timeout = math.ceil(HEARTBEAT_TIMEOUT_S * SPEED / STEP_PERIOD_S)
    beyond = math.hypot(final["base"][0] - cut["base"][0], final["base"][1] - cut["base"][1])
    record_property("deadman_travel_after_cut_m", beyond)
    print(f"heartbeat cut: {final['step'] - cut['step']} steps, {beyond:.3f} m more")
    assert final["step"] - cut["step"] <= during_timeout + 2, (cut["step"], final["step"])
    assert pose_error(final, bx + 1.0, by, 0.0)[0] > 0.3


def foxglove_client(stack: Stack):
    """A Foxglove protocol client of `up`'s bridge, once it serves (it is not in /health)."""
    from tests.foxglove_client import FoxgloveClient

    connected: list[FoxgloveClient] = []

    def connect() -> bool:
        try:
            connected.append(FoxgloveClient(f"ws://127.0.0.1:{stack.foxglove_port}"))
        except OSError:
            return False
        return True

    stack.wait(connect)
    return connected[0]


def test_a_foxglove_client_watches_the_robot_live_and_its_pose_tool_walks_it(stack):
    from tests.foxglove_client import pose_stamped

    start = stack.wait(standing_still(stack))
    bx, by, *_ = start["base"]
    goal = (bx + 0.3, by - 0.1, 0.5)
    with foxglove_client(stack) as client:
        assert client.receive_until(lambda: "foxglove/tf" in client.channels)
        client.subscribe(["foxglove/tf", "foxglove/scene"])
        assert client.receive_until(lambda: client.received("foxglove/tf"))
        [pelvis] = [
            tf for tf in client.received("foxglove/tf")[-1]["transforms"]
            if tf["child_frame_id"] == "pelvis"
        ]  # fmt: skip
        assert pelvis["translation"]["x"] == pytest.approx(bx, abs=0.02)  # the robot, live
        client.advertise(1, "/move_base_simple/goal", "geometry_msgs/PoseStamped")
        client.publish(1, pose_stamped(*goal))
        stack.wait(lambda: stack.state()["mode"] == "walking")
        final = stack.wait(standing_still(stack))
    distance, yaw = pose_error(final, *goal)
    assert distance <= 0.03 and yaw <= math.radians(5), final


def test_a_foxglove_teleop_twist_walks_the_robot_and_its_stop_button_stands_it(stack):
    from tests.foxglove_client import twist

    start = stack.wait(standing_still(stack))
    bx, by, _, _, _, yaw = start["base"]
    with foxglove_client(stack) as client:
        assert client.receive_until(lambda: client.server_info is not None)
        client.advertise(1, "/cmd_vel", "geometry_msgs/Twist")
        # as the Teleop panel sends a held "up" button at its default rate, 1 Hz: slower than
        # the navigator's stick timeout, the bridge holds the stick in between
        for _ in range(int(PATIENCE_S)):
            client.publish(1, twist(x=1.0))
            time.sleep(1.0)
            if stack.state()["step"] >= start["step"] + 6:
                break
        assert stack.state()["step"] >= start["step"] + 6
        client.publish(1, twist())  # the stop button: all zeros
        final = stack.wait(standing_still(stack))
    dx, dy = final["base"][0] - bx, final["base"][1] - by
    forward = dx * math.cos(yaw) + dy * math.sin(yaw)
    print(f"foxglove teleop: {final['step'] - start['step']} steps, {forward:.3f} m forward")
    assert forward > 0.15, (start["base"], final["base"])
    assert final["mode"] != "fallen"


def test_ctrl_c_stops_everything_within_2_s_leaving_a_complete_mcap(stack):
    states = Inbox()
    stack.bus.subscribe(ROBOT_STATE_KEY, states)
    assert states.wait_count(10)
    stack.bus.close()
    stack.bus = None
    elapsed = stack.stop()
    assert stack.process.returncode == 0
    assert elapsed < 2.5, elapsed  # 2 s goal, a little slack for a loaded CI machine
    from services.common.mcap_log import is_complete

    [log] = sorted(stack.log_dir.glob("*.mcap"))
    assert is_complete(log)
    check_recording(log, stack.process.stdout.read())


# jsonschema takes ~0.6 ms a message: the whole module's 5 ms channels (~60,000 messages) took
# 40 s. Each channel's first messages and every 20th after them are validated; every message is
# parsed and counted (tests/test_recorder.py validates every message of every channel).
VALIDATED_IN_FULL = 500
VALIDATED_STRIDE = 20


def check_recording(path: Path, up_stdout: str) -> None:
    """Every railstep channel carries its JSON Schema; every message validates against it;
    nothing the robot published was lost (its own tick count, printed when it stops)."""
    import jsonschema
    from mcap.reader import make_reader

    from schemas import TOPICS, json_schema, schema_name

    with path.open("rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        schemas = {sid: sch for sid, sch in summary.schemas.items()}
        channels = {c.topic: c for c in summary.channels.values()}
        for topic in (t.key_expr for t in TOPICS if "*" not in t.key_expr):
            if topic in channels:  # every stream the stack used
                schema = schemas[channels[topic].schema_id]
                assert (
                    schema.encoding == "jsonschema" and channels[topic].message_encoding == "json"
                )
                model = next(t.model for t in TOPICS if t.key_expr == topic)
                assert schema.name == schema_name(model)
                assert json.loads(schema.data) == json_schema(model)
        assert {
            "railstep/robot/state",
            "railstep/milestone",
            "railstep/joint/command",
            "railstep/target",
        } <= set(channels)
        validators = {
            cid: jsonschema.Draft202012Validator(json.loads(schemas[c.schema_id].data))
            for cid, c in summary.channels.items()
            if c.topic.startswith("railstep/")
        }
        counts: dict[str, int] = {}
        state_stamps: list[float] = []
        for _schema, channel, message in reader.iter_messages():
            if channel.id in validators:
                data = json.loads(message.data)
                count = counts[channel.topic] = counts.get(channel.topic, 0) + 1
                if count <= VALIDATED_IN_FULL or count % VALIDATED_STRIDE == 0:
                    validators[channel.id].validate(data)
                if channel.topic == "railstep/robot/state":
                    state_stamps.append(data["t"])
    recorded, expected, last, ticks = tick_figures(state_stamps, up_stdout)
    assert last == ticks, (last, ticks)
    assert recorded == expected, (recorded, expected, "missing ticks", missing_ticks(state_stamps))
    assert min(state_stamps) < 1.0, "the recorder heard the robot from its first second"


def tick_figures(state_stamps: list[float], up_stdout: str) -> tuple[int, int, int, int]:
    """(robot states recorded, ticks from the first of them to the last, the last's tick
    number, the robot's tick count from its exit line in ``up_stdout``): every 5 ms tick is
    recorded when the first two and the last two agree. The recorder's subscription may
    reach the robot a few ticks after the robot starts: the count starts at its first."""
    import re

    ticks = int(re.search(r"after (\d+) ticks", up_stdout).group(1))
    first, last = min(state_stamps), max(state_stamps)
    expected = round((last - first) / JOINT_STATE_PERIOD_S) + 1
    return len(state_stamps), expected, round(last / JOINT_STATE_PERIOD_S), ticks


def missing_ticks(state_stamps: list[float]) -> list[tuple[int, int]]:
    """The ranges (first, last tick number) of ticks between the first and the last of
    ``state_stamps`` (robot clock, s) that are not there; a tick there twice is (n, -2)."""
    numbers = sorted(round(t / JOINT_STATE_PERIOD_S) for t in state_stamps)
    gaps = [(a + 1, b - 1) for a, b in itertools.pairwise(numbers) if b - a > 1]
    twice = [(a, -2) for a, b in itertools.pairwise(numbers) if a == b]
    return gaps + twice
