"""Bad input on the bus: malformed, oversized and wrong-schema payloads on every key the
services subscribe to, fuzzed with hypothesis.

First the codec in-process (whatever the bytes, ``decode`` returns a message or raises
MessageError, never anything else), then the five services as real processes on zenoh over
loopback (scouting off, explicit endpoints): each keeps running, keeps its liveliness token,
logs the rejections on ``railstep/log/<service>`` and still answers a valid message.
"""

import json
import logging
import os
import signal
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robot_sim import model
from schemas import (
    HEARTBEAT_KEY,
    JOINT_COMMAND_KEY,
    JOINT_COMMANDS_KEY,
    MILESTONE_KEY,
    ROBOT_STATE_KEY,
    ROBOT_TICKS_KEY,
    ROBOT_VIEW_KEY,
    STEP_REQUEST_KEY,
    STOP_KEY,
    TARGET_KEY,
    Heartbeat,
    JointCommand,
    JointState,
    LogRecord,
    Milestone,
    RobotState,
    RobotTicks,
    StepRequest,
    StopCommand,
    Target,
)
from schemas.errors import MessageError
from schemas.messages import Message
from schemas.registry import decode, encode, model_for_key
from services.common.bus import InMemoryBus, InMemoryNetwork, ZenohBus
from services.common.mcap_log import iter_raw_records
from services.common.zenoh_config import build_zenoh_config
from tests.test_api import milestone, robot_state
from tests.test_bus import PATIENCE_S, free_tcp_endpoint, wait_until

REPO = Path(__file__).resolve().parents[1]
FUZZ_KEYS = (
    TARGET_KEY,
    STOP_KEY,
    HEARTBEAT_KEY,
    STEP_REQUEST_KEY,
    MILESTONE_KEY,
    JOINT_COMMAND_KEY,
    ROBOT_STATE_KEY,
    ROBOT_VIEW_KEY,  # the 40 Hz view the navigator and the api read
    "railstep/log/fuzzer",  # the api's monitor, the recorder and the operator read logs
    ROBOT_TICKS_KEY,  # the recorder's blocks (and the Foxglove bridge's ticks)
    JOINT_COMMANDS_KEY,
)
# The recorder takes every key but the per-tick ones it gets in blocks.
RECORDER_KEYS = tuple(key for key in FUZZ_KEYS if key not in (JOINT_COMMAND_KEY, ROBOT_STATE_KEY))
VALID_SAMPLES: tuple[Message, ...] = (
    Target(t=1.0, x=0.5, y=0.0, source="fuzz"),
    StopCommand(t=1.0, source="fuzz"),
    Heartbeat(t=1.0, source="fuzz", seq=1),
    StepRequest(t=1.0, i=3, left=(0.0, 0.1, 0.0), right=(0.0, -0.1, 0.0)),
    milestone(),
    JointCommand(t=1.0, names=model.JOINT_NAMES, positions=(0.0,) * 12, seq=1),
    robot_state(),
    LogRecord(t=1.0, level="warning", service="fuzzer", message="fuzz"),
)
STARTUP_S = 60.0  # s for all five services to be up
MiB = 1 << 20
# Payloads too large for any real message (the largest is a few KiB), none of them valid.
OVERSIZED: tuple[bytes, ...] = (
    b"[" * MiB,  # nesting far past any parser's recursion limit
    b'{"t": ' + b"9" * (2 * MiB) + b"}",  # a number of two million digits
    b"\x00" * (4 * MiB),
    b'{"t": 1, "source": "' + b"\xff" * MiB + b'"}',  # invalid UTF-8 in a string
    json.dumps({"t": 1.0, "x": [0.0] * 200_000}).encode(),
)

# -- strategies ----------------------------------------------------------------------------
json_scalars = (
    st.none()
    | st.booleans()
    | st.integers(min_value=-(2**70), max_value=2**70)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=20)
)
json_values = st.recursive(
    json_scalars,
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=8), inner),
    max_leaves=25,
)
model_fields = sorted({name for sample in VALID_SAMPLES for name in type(sample).model_fields})


@st.composite
def schema_shaped(draw: st.DrawFn) -> bytes:
    """An object with real field names and random values: the wrong types in the right
    places (NaN and infinity included, which Python's json writes as bare tokens)."""
    names = draw(st.lists(st.sampled_from(model_fields), max_size=8, unique=True))
    body = {name: draw(json_values) for name in names}
    return json.dumps(body, allow_nan=True).encode()


@st.composite
def truncated(draw: st.DrawFn) -> bytes:
    payload = encode(draw(st.sampled_from(VALID_SAMPLES)))
    return payload[: draw(st.integers(0, len(payload) - 1))]


@st.composite
def one_field_off(draw: st.DrawFn) -> bytes:
    """A valid message with one field replaced or removed."""
    body = json.loads(encode(draw(st.sampled_from(VALID_SAMPLES))))
    name = draw(st.sampled_from(sorted(body)))
    if draw(st.booleans()):
        del body[name]
    else:
        body[name] = draw(json_values)
    return json.dumps(body, allow_nan=True).encode()


payloads = st.one_of(
    st.binary(max_size=300),
    st.text(max_size=100).map(lambda text: text.encode("utf-8", errors="surrogatepass")),
    json_values.map(lambda value: json.dumps(value, allow_nan=True).encode()),
    schema_shaped(),
    truncated(),
    one_field_off(),
)


def wrong_key_pairs() -> list[tuple[str, bytes]]:
    """Every valid sample on every key of another model: valid JSON, wrong schema."""
    return [
        (key, encode(sample))
        for sample in VALID_SAMPLES
        for key in FUZZ_KEYS
        if model_for_key(key) is not type(sample)
    ]


# -- the codec, in-process -----------------------------------------------------------------
@settings(max_examples=300, deadline=None)
@given(key=st.sampled_from(FUZZ_KEYS), payload=payloads)
def test_decode_returns_a_message_or_raises_message_error(key, payload):
    try:
        message = decode(key, payload)
    except MessageError as error:
        assert key in str(error)
        return
    assert isinstance(message, model_for_key(key))


@pytest.mark.parametrize("payload", OVERSIZED, ids=["nesting", "digits", "nul", "utf8", "array"])
def test_oversized_garbage_is_a_message_error(payload):
    for key in FUZZ_KEYS:
        with pytest.raises(MessageError):
            decode(key, payload)


def test_wrong_schema_is_a_message_error():
    for key, payload in wrong_key_pairs():
        with pytest.raises(MessageError):
            decode(key, payload)


def test_a_schema_valid_but_oversized_message_is_dropped_by_the_bus():
    network = InMemoryNetwork()
    sender, receiver = InMemoryBus(network), InMemoryBus(network)
    received: list[Message] = []
    receiver.subscribe(TARGET_KEY, lambda _key, message: received.append(message))
    huge = Target(t=1.0, x=0.5, y=0.0, source="x" * (2 * MiB))
    sender.publish_raw(TARGET_KEY, encode(huge))
    sender.publish(TARGET_KEY, Target(t=2.0, x=0.5, y=0.0, source="fuzz"))
    assert [message.t for message in received] == [2.0]


# -- the services, as processes ------------------------------------------------------------
class Heard:
    """What one test bus heard: latest message per type, log lines per service."""

    def __init__(self) -> None:
        self.latest: dict[type, Message] = {}
        self.seen: list[Message] = []
        self.logs: list[LogRecord] = []
        self._changed = threading.Condition()

    def __call__(self, _key: str, message: Message) -> None:
        if isinstance(message, RobotTicks):  # the joint states travel in the robot's blocks
            message = message.ticks[-1].joint_state()
        with self._changed:
            self.latest[type(message)] = message
            if isinstance(message, LogRecord):
                self.logs.append(message)
            elif not isinstance(message, RobotState | JointState):  # the robot's floods
                self.seen.append(message)
            self._changed.notify_all()

    def wait_for(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        with self._changed:
            return self._changed.wait_for(predicate, timeout_s)

    def logged(self, text: str) -> bool:
        with self._changed:
            return any(text in record.message for record in self.logs)


@dataclass
class Service:
    name: str  # its liveliness name
    bus: ZenohBus  # the test's peer; the service is its only client
    proc: subprocess.Popen
    output: Path
    keys: tuple[str, ...]  # what it subscribes to
    heard: Heard = field(default_factory=Heard)
    port: int = 0  # the api's HTTP port
    log_dir: Path | None = None  # the recorder's

    def text(self) -> str:
        return self.output.read_text(errors="replace")


def _free_port() -> int:
    return int(free_tcp_endpoint().rsplit(":", 1)[1])


SPECS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    # liveliness name: (module and its flags, keys it subscribes to)
    "navigator": (
        ("services.navigator",),
        (TARGET_KEY, STOP_KEY, HEARTBEAT_KEY, STEP_REQUEST_KEY, ROBOT_VIEW_KEY),
    ),
    "robot": (
        ("services.robot", "--backend", "kinematic", "--speed", "0"),
        (JOINT_COMMAND_KEY,),
    ),
    "pattern-generator": (("services.pattern_generator",), (ROBOT_STATE_KEY, MILESTONE_KEY)),
    "api": (
        ("services.api", "--expect", "api"),
        (ROBOT_VIEW_KEY, MILESTONE_KEY, TARGET_KEY, STOP_KEY),
    ),
    "recorder": (("services.recorder",), RECORDER_KEYS),
}


def start_service(name: str, tmp_path: Path) -> Service:
    (module, *flags), keys = SPECS[name]
    endpoint = free_tcp_endpoint()
    bus = ZenohBus(build_zenoh_config(mode="peer", listen=[endpoint], multicast_scouting=False))
    extra: list[str] = []
    port, log_dir = 0, None
    if name == "api":
        port = _free_port()
        extra = ["--port", str(port)]
    if name == "recorder":
        log_dir = tmp_path / "recordings"
        extra = ["--log-dir", str(log_dir), "--no-foxglove"]
    command = [
        sys.executable, "-m", module, *flags, *extra,
        "--mode", "client", "--connect", endpoint, "--no-multicast-scouting",
    ]  # fmt: skip
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    env.pop("ZENOH_CONFIG", None)
    env.pop("RAILSTEP_API_TOKEN", None)
    output = tmp_path / f"{name}.out"
    with output.open("w") as sink:  # a file: a pipe nobody reads would fill and block
        proc = subprocess.Popen(command, cwd=REPO, env=env, stdout=sink, stderr=subprocess.STDOUT)
    service = Service(name, bus, proc, output, keys, port=port, log_dir=log_dir)
    for key in ANSWER_KEYS:
        bus.subscribe(key, service.heard)
    return service


# What the test buses listen to: the services' answers and log lines.
ANSWER_KEYS = ("railstep/log/*", MILESTONE_KEY, JOINT_COMMAND_KEY, ROBOT_STATE_KEY, ROBOT_TICKS_KEY)


@pytest.fixture(scope="module")
def services(tmp_path_factory) -> Iterator[dict[str, Service]]:
    tmp_path = tmp_path_factory.mktemp("fuzz")
    # A session hears its own puts: the test buses drop the fuzz too, quietly please.
    bus_logger = logging.getLogger("railstep.bus")
    level = bus_logger.level
    bus_logger.setLevel(logging.ERROR)
    started = {name: start_service(name, tmp_path) for name in SPECS}  # all start at once
    try:
        for service in started.values():
            # Five interpreters importing at once on two shared cores: starting is slow, and
            # it is not what is tested here.
            ready = service.bus.wait_for_services([service.name], STARTUP_S)
            assert ready, f"{service.name} not up in {STARTUP_S:g} s:\n{service.text()}"
        yield started
    finally:
        bus_logger.setLevel(level)
        for service in started.values():
            if service.proc.poll() is None:
                service.proc.kill()
                service.proc.wait()
            service.bus.close()


def publish_everywhere(services: dict[str, Service], key: str, payload: bytes) -> None:
    for service in services.values():
        service.bus.publish_raw(key, payload)


# How each service shows it still works: send a valid message, see its answer.
def navigator_answers(service: Service, probe: int) -> bool:
    request = StepRequest(t=2.0, i=probe, left=(0.0, 0.1, 0.0), right=(0.0, -0.1, 0.0))

    def answered() -> bool:
        service.bus.publish(STEP_REQUEST_KEY, request)
        service.bus.publish(TARGET_KEY, Target(t=2.0, x=0.4, y=0.1, source="fuzz"))
        return service.heard.wait_for(
            lambda: any(isinstance(m, Milestone) and m.i == probe for m in service.heard.seen),
            0.2,
        )

    return wait_until(answered)


def robot_answers(service: Service, probe: int) -> bool:
    def answered() -> bool:
        state = service.heard.latest.get(RobotState)
        joints = service.heard.latest.get(JointState)
        if state is None or joints is None:
            return False
        command = JointCommand(
            t=state.t, names=model.JOINT_NAMES, positions=joints.positions, seq=probe, step=probe
        )
        service.bus.publish(JOINT_COMMAND_KEY, command)
        return service.heard.wait_for(lambda: service.heard.latest[RobotState].step == probe, 0.2)

    return wait_until(answered)


def pattern_generator_answers(service: Service, probe: int) -> bool:
    before = sum(isinstance(m, JointCommand) for m in service.heard.seen)
    t = [100.0 * probe]

    def answered() -> bool:
        t[0] += 0.005
        service.bus.publish(ROBOT_STATE_KEY, robot_state().model_copy(update={"t": t[0]}))
        return service.heard.wait_for(
            lambda: sum(isinstance(m, JointCommand) for m in service.heard.seen) > before, 0.2
        )

    return wait_until(answered)


def api_answers(service: Service, probe: int) -> bool:
    x = 0.001 * probe
    state = robot_state((x, 0.0, 0.8, 0.0, 0.0, 0.0))
    with httpx.Client(base_url=f"http://127.0.0.1:{service.port}", timeout=PATIENCE_S) as client:

        def answered() -> bool:
            service.bus.publish(ROBOT_VIEW_KEY, state)
            try:
                base = client.get("/state").json()["base"]
            except httpx.TransportError:
                return False
            return base is not None and base[0] == x

        return wait_until(answered)


def recorder_answers(service: Service, probe: int) -> bool:
    source = f"fuzz-probe-{probe}"

    def on_disk() -> bool:
        service.bus.publish(HEARTBEAT_KEY, Heartbeat(t=3.0, source=source, seq=probe))
        assert service.log_dir is not None
        for path in service.log_dir.glob("*.mcap"):
            records = iter_raw_records(path, topics=[HEARTBEAT_KEY], on_truncated=lambda *_: None)
            if any(source.encode() in record.data for record in records):
                return True
        return False

    return wait_until(on_disk)


ANSWERS: dict[str, Callable[[Service, int], bool]] = {
    "navigator": navigator_answers,
    "robot": robot_answers,
    "pattern-generator": pattern_generator_answers,
    "api": api_answers,
    "recorder": recorder_answers,
}


def assert_healthy(service: Service, probe: int) -> None:
    assert service.proc.poll() is None, f"{service.name} died:\n{service.text()[-3000:]}"
    assert service.name in service.bus.alive_services(), service.name
    assert ANSWERS[service.name](service, probe), f"{service.name} stopped answering"


def test_every_service_answers_before_the_fuzz(services):
    for service in services.values():
        assert_healthy(service, probe=1)


def test_every_service_survives_fuzzed_payloads_and_logs_them(services):
    @settings(
        max_examples=150,
        deadline=None,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    @given(payload=payloads)
    def fuzz(payload: bytes) -> None:
        for key in FUZZ_KEYS:
            publish_everywhere(services, key, payload)

    fuzz()
    for key, payload in wrong_key_pairs():
        publish_everywhere(services, key, payload)
    for service in services.values():
        assert_healthy(service, probe=2)
        drops = sum("dropped message on" in record.message for record in service.heard.logs)
        print(f"{service.name}: {drops} rejections logged")
        # one line per key, then one per 10 s with a count: not one per message (~3.7 before)
        assert drops <= 4 * len(FUZZ_KEYS), f"{service.name}: {drops} rejection lines"
        for key in service.keys:
            # Sent again until heard: periodic keys drop under congestion, like the robot's.
            def rejection_logged(key: str = key, service: Service = service) -> bool:
                service.bus.publish_raw(key, b"{not json")
                return service.heard.wait_for(
                    lambda: service.heard.logged(f"dropped message on {key}"), 0.2
                )

            assert wait_until(rejection_logged), f"{service.name}: no rejection logged on {key}"


def test_every_service_survives_oversized_payloads(services):
    for payload in OVERSIZED:
        for key in FUZZ_KEYS:
            publish_everywhere(services, key, payload)
    for service in services.values():
        assert_healthy(service, probe=3)


def test_every_service_then_stops_cleanly(services):
    for service in services.values():
        service.proc.send_signal(signal.SIGTERM)
    for service in services.values():
        try:
            code = service.proc.wait(PATIENCE_S)
        except subprocess.TimeoutExpired:
            code = None  # hung on its way out: its log says where
        assert code == 0, f"{service.name} exit {code}:\n{service.text()[-3000:]}"
        assert "Traceback" not in service.text(), service.text()[-3000:]
