"""The recorder as a real subprocess on loopback zenoh: what it writes, schemas and Foxglove.

Also home of the helpers the log-tool and replay tests share: a test-side bus, a recorder
process, a stream of every railstep message, and a small JSON Schema validator used when the
``jsonschema`` package is not installed.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from robot_sim import kinematics, model
from schemas import (
    HEARTBEAT_KEY,
    JOINT_COMMAND_KEY,
    JOINT_COMMANDS_KEY,
    JOINT_STATE_KEY,
    MILESTONE_KEY,
    ROBOT_STATE_KEY,
    ROBOT_TICKS_KEY,
    ROBOT_TICKS_PER_BLOCK,
    STEP_REQUEST_KEY,
    STOP_KEY,
    TARGET_KEY,
    CommandTick,
    Contacts,
    Heartbeat,
    JointCommand,
    JointCommands,
    JointState,
    LogRecord,
    Milestone,
    RobotState,
    RobotTick,
    RobotTicks,
    StepRequest,
    StopCommand,
    Target,
    decode,
    json_schema,
    log_key,
    model_for_key,
    schema_name,
)
from schemas.messages import Message
from services.common.bus import ZenohBus
from services.common.mcap_log import is_complete, iter_raw_records, read_recording
from services.common.zenoh_config import build_zenoh_config
from services.recorder import core, foxglove
from services.recorder.foxglove_schemas import (
    FRAME_TRANSFORMS,
    LOG,
    SCENE_UPDATE,
    foxglove_schema,
)
from tests.test_bus import PATIENCE_S, free_tcp_endpoint, wait_until

REPO = Path(__file__).resolve().parents[1]

try:  # a dev extra; without it the fallback below checks the subset of JSON Schema we use
    import jsonschema
except ImportError:  # pragma: no cover - depends on the environment
    jsonschema = None


# -- JSON Schema checking ----------------------------------------------------------------------


def _resolve(schema: dict[str, Any], root: dict[str, Any]) -> dict[str, Any]:
    while "$ref" in schema:
        node: Any = root
        for part in schema["$ref"].removeprefix("#/").split("/"):
            node = node[part]
        schema = {**node, **{k: v for k, v in schema.items() if k != "$ref"}}
    return schema


_TYPES = {
    "object": dict,
    "array": list,
    "string": str,
    "boolean": bool,
    "null": type(None),
}


def _errors(value: Any, schema: dict[str, Any], root: dict[str, Any], where: str) -> list[str]:
    """Violations of the JSON Schema subset pydantic and our Foxglove schemas use."""
    schema = _resolve(schema, root)
    out: list[str] = []
    for key in ("anyOf", "oneOf"):
        if key in schema:
            matches = [not _errors(value, option, root, where) for option in schema[key]]
            if not (any(matches) if key == "anyOf" else sum(matches) == 1):
                out.append(f"{where}: no {key} branch fits {value!r}")
    if "const" in schema and value != schema["const"]:
        out.append(f"{where}: {value!r} != {schema['const']!r}")
    if "enum" in schema and value not in schema["enum"]:
        out.append(f"{where}: {value!r} not in {schema['enum']}")
    kind = schema.get("type")
    if kind in ("number", "integer"):
        is_number = isinstance(value, int | float) and not isinstance(value, bool)
        if not is_number or (kind == "integer" and not float(value).is_integer()):
            return [*out, f"{where}: {value!r} is not {kind}"]
        if "minimum" in schema and value < schema["minimum"]:
            out.append(f"{where}: {value} < {schema['minimum']}")
        if "maximum" in schema and value > schema["maximum"]:
            out.append(f"{where}: {value} > {schema['maximum']}")
    elif kind is not None and not isinstance(value, _TYPES[kind]):
        return [*out, f"{where}: {value!r} is not {kind}"]
    if isinstance(value, dict):
        properties = schema.get("properties", {})
        for name in schema.get("required", []):
            if name not in value:
                out.append(f"{where}: missing {name}")
        for name, item in value.items():
            if name in properties:
                out += _errors(item, properties[name], root, f"{where}.{name}")
            elif schema.get("additionalProperties") is False:
                out.append(f"{where}: unexpected field {name}")
    if isinstance(value, list):
        if "prefixItems" in schema:
            items = schema["prefixItems"]
            if len(value) != len(items) and schema.get("items") is False:
                out.append(f"{where}: {len(value)} items for {len(items)}")
            for index, (item, sub) in enumerate(zip(value, items, strict=False)):
                out += _errors(item, sub, root, f"{where}[{index}]")
        elif isinstance(schema.get("items"), dict):
            for index, item in enumerate(value):
                out += _errors(item, schema["items"], root, f"{where}[{index}]")
        if "minItems" in schema and len(value) < schema["minItems"]:
            out.append(f"{where}: fewer than {schema['minItems']} items")
        if "maxItems" in schema and len(value) > schema["maxItems"]:
            out.append(f"{where}: more than {schema['maxItems']} items")
    if isinstance(value, str) and len(value) < schema.get("minLength", 0):
        out.append(f"{where}: shorter than {schema['minLength']}")
    return out


def schema_errors(value: Any, schema: dict[str, Any]) -> list[str]:
    """Why ``value`` does not validate against ``schema`` (empty when it does)."""
    if jsonschema is not None:
        validator = jsonschema.validators.validator_for(schema)(schema)
        return [error.message for error in validator.iter_errors(value)]
    return _errors(value, schema, schema, "$")


def test_schema_checker_can_fail():
    schema = foxglove_schema(LOG, strict=True)
    good = {"timestamp": {"sec": 1, "nsec": 2}, "level": 2, "message": "m", "name": "n"}
    assert schema_errors(good, schema) == []
    assert schema_errors({**good, "level": 9}, schema)
    assert schema_errors({**good, "mesage": "typo"}, schema)
    assert schema_errors({**good, "timestamp": {"sec": 1, "nsec": -1}}, schema)
    robot = json_schema(RobotState)
    assert schema_errors(json.loads(robot_state(1).model_dump_json()), robot) == []
    assert schema_errors({**json.loads(robot_state(1).model_dump_json()), "base": [1, 2]}, robot)


# -- a stream of every railstep message ---------------------------------------------------------


def robot_state(step: int, t: float | None = None, *, x: float = 0.0) -> RobotState:
    return RobotState(
        t=step * 0.01 if t is None else t,
        base=(x + 0.001 * step, 0.0, 0.22, 0.0, 0.0, 0.002 * step),
        left_foot=(x + 0.001 * step, 0.044, 0.0, 0.0),
        right_foot=(x + 0.001 * step, -0.044, 0.0, 0.0),
        contacts=Contacts(left=True, right=step % 2 == 0),
        cop=None if step % 3 else (0.01, 0.0),
        fallen=False,
        step=step // 50,
        walking=step > 10,
    )


STANDING = tuple(float(a) for a in kinematics.standing_joint_angles())
STILL_JOINTS = {"positions": STANDING, "velocities": (0.0,) * 12}


def joint_state(step: int, t: float | None = None) -> JointState:
    return JointState(
        t=step * 0.005 if t is None else t,
        names=model.JOINT_NAMES,
        positions=tuple(a + 0.001 * step for a in STANDING),
        velocities=(0.0,) * 12,
    )


def milestone(index: int) -> Milestone:
    return Milestone(
        t=index * 0.5,
        i=index,
        swing="left" if index % 2 else "right",
        left=(0.05 * index, 0.044, 0.0),
        right=(0.05 * index, -0.044, 0.0),
        com=(0.05 * index, 0.0, 0.0),
        target=(1.0, 0.5, 0.3),
        s=None,
        feasible=True,
        escape=False,
    )


def stream(scale: int = 1) -> list[tuple[str, Message]]:
    """Every message kind of the contract, interleaved as a run would: ~560 x scale messages."""
    out: list[tuple[str, Message]] = [
        (TARGET_KEY, Target(t=0.0, x=1.0, y=0.5, theta=0.3, source="test"))
    ]
    for step in range(200 * scale):
        out.append((JOINT_STATE_KEY, joint_state(step)))
        if step % 2 == 0:
            out.append((ROBOT_STATE_KEY, robot_state(step // 2)))
            names, positions = model.JOINT_NAMES, STANDING
            command = JointCommand(t=step * 0.005, names=names, positions=positions, seq=step)
            out.append((JOINT_COMMAND_KEY, command))
        if step % 20 == 0:
            out.append((HEARTBEAT_KEY, Heartbeat(t=step * 0.005, source="test", seq=step)))
            index = step // 20
            out.append(
                (
                    STEP_REQUEST_KEY,
                    StepRequest(t=step * 0.005, i=index, left=(0, 0.044, 0), right=(0, -0.044, 0)),
                )
            )  # noqa: E501
            out.append((MILESTONE_KEY, milestone(index)))
        if step % 40 == 0:
            record = LogRecord(t=step * 0.005, level="warning", service="navigator", message="m")
            out.append((log_key("navigator"), record))
    out.append((STOP_KEY, StopCommand(t=1.0, source="test", reason="end")))
    return out


def one_tick(state: RobotState) -> RobotTicks:
    """A block of the one tick ``state`` (standing still), as a robot flushing at shutdown."""
    return RobotTicks(t=state.t, ticks=(RobotTick(state=state, **STILL_JOINTS, age_s=0.0),))


def in_blocks(messages: list[tuple[str, Message]]) -> list[tuple[str, Message]]:
    """``messages`` as the live bus carries them (contract v2): each robot state with the joint
    state of its t in the robot's RobotTicks blocks, the commands in JointCommands blocks,
    ROBOT_TICKS_PER_BLOCK per block (the rest in a last, shorter one); joint states without a
    robot state of their t are left out; every other message as it is, in order."""
    out: list[tuple[str, Message]] = []
    joints: dict[float, JointState] = {}
    ticks: list[RobotTick] = []
    commands: list[CommandTick] = []

    def flush_ticks() -> None:
        if ticks:
            out.append((ROBOT_TICKS_KEY, RobotTicks(t=ticks[-1].state.t, ticks=tuple(ticks))))
            ticks.clear()

    def flush_commands() -> None:
        if commands:
            block = JointCommands(t=commands[-1].command.t, ticks=tuple(commands))
            out.append((JOINT_COMMANDS_KEY, block))
            commands.clear()

    for key, message in messages:
        if key == JOINT_STATE_KEY:
            joints[message.t] = message
        elif key == ROBOT_STATE_KEY:
            measured = joints.pop(message.t)
            age = 0.001 * (ROBOT_TICKS_PER_BLOCK - 1 - len(ticks))
            ticks.append(
                RobotTick(
                    state=message,
                    positions=measured.positions,
                    velocities=measured.velocities,
                    age_s=age,
                )
            )
            if len(ticks) == ROBOT_TICKS_PER_BLOCK:
                flush_ticks()
        elif key == JOINT_COMMAND_KEY:
            commands.append(CommandTick(command=message, age_s=0.0))
            if len(commands) == ROBOT_TICKS_PER_BLOCK:
                flush_commands()
        else:
            out.append((key, message))
    flush_ticks()
    flush_commands()
    return out


def per_tick(messages: list[tuple[str, Message]]) -> list[tuple[str, Message]]:
    """What a recording holds of ``messages``: each block as its per-tick messages."""
    out: list[tuple[str, Message]] = []
    for key, message in messages:
        ticks = core.unpack(message)
        out.extend((k, m) for k, m, _age in ticks) if ticks else out.append((key, message))
    return out


# -- processes -----------------------------------------------------------------------------------


# The bus sends periodic streams with congestion control DROP, and zenoh's defaults drop after
# 1 ms with 2 batches queued: on a loaded 2-core machine a sender's TX thread descheduled for a
# millisecond lost 1-7 of 500 messages at 2 kHz (a plain subscriber process too). Exact counts
# need a sender that waits longer; every test-side session and process under test gets this.
SENDER_CFG = (
    "transport/link/tx/queue/congestion_control/drop/wait_before_drop:500000",
    "transport/link/tx/queue/size/data:16",
)


def open_test_bus(endpoint: str, prefix: str = "") -> ZenohBus:
    """The test's peer, listening on ``endpoint``; the processes under test are its clients."""
    config = build_zenoh_config(
        mode="peer", listen=[endpoint], multicast_scouting=False, cfg=SENDER_CFG
    )
    return ZenohBus(config, prefix=prefix)


def open_client_bus(endpoint: str, prefix: str = "") -> ZenohBus:
    """Another test-side bus: a client of the test's peer."""
    config = build_zenoh_config(
        mode="client", connect=[endpoint], multicast_scouting=False, cfg=SENDER_CFG
    )
    return ZenohBus(config, prefix=prefix)


def client_flags(endpoint: str) -> list[str]:
    flags = ["--mode", "client", "--connect", endpoint, "--no-multicast-scouting"]
    for cfg in SENDER_CFG:
        flags += ["--cfg", cfg]
    return flags


def railstep(*args: str, **kwargs: Any) -> subprocess.CompletedProcess:
    """Run ``railstep ARGS`` to completion (stdout and stderr captured as text)."""
    return subprocess.run(
        [sys.executable, "-m", "operator_cli.cli", *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
        **kwargs,
    )


def start_recorder(log_dir: Path, endpoint: str, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "operator_cli.cli", "recorder", "--log-dir", str(log_dir)]
        + list(extra)
        + client_flags(endpoint),
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )


def recorded(path: Path, topic: str | None = None) -> list:
    """What ``path`` holds so far (linear read of a file still being written, or whole)."""
    topics = None if topic is None else [topic]
    return list(iter_raw_records(path, topics=topics, on_truncated=lambda *_: None))


def only_file(log_dir: Path) -> Path:
    files = sorted(log_dir.glob("*.mcap"))
    assert len(files) == 1, files
    return files[0]


def handshake(bus: ZenohBus, log_dir: Path) -> Path:
    """Publish probes until the recorder has one on disk: subscriptions propagate asynchronously.

    Probes are heartbeats from source 'probe'; returns the file being written.
    """
    seq = 0

    def probe_on_disk() -> bool:
        nonlocal seq
        seq += 1
        bus.publish(HEARTBEAT_KEY, Heartbeat(t=0.0, source="probe", seq=seq))
        time.sleep(0.02)
        files = sorted(log_dir.glob("*.mcap"))
        return bool(files) and bool(recorded(files[0], HEARTBEAT_KEY))

    assert wait_until(probe_on_disk, PATIENCE_S), "the recorder never recorded a probe"
    return only_file(log_dir)


def publish_all(bus: ZenohBus, messages: list[tuple[str, Message]], pause_s: float = 0.0005):
    for key, message in messages:
        bus.publish(key, message)
        time.sleep(pause_s)  # periodic keys drop under congestion: do not burst


def stop(process: subprocess.Popen, sig: int = signal.SIGTERM) -> int:
    process.send_signal(sig)
    try:
        return process.wait(timeout=PATIENCE_S)
    finally:
        if process.poll() is None:
            process.kill()


@pytest.fixture
def endpoint() -> str:
    return free_tcp_endpoint()


@pytest.fixture
def bus(endpoint) -> Iterator[ZenohBus]:
    with open_test_bus(endpoint) as test_bus:
        yield test_bus


def record_stream(tmp_path: Path, endpoint: str, bus: ZenohBus, messages, *extra: str) -> Path:
    """Start a recorder, publish ``messages`` once it listens, stop it with SIGTERM."""
    log_dir = tmp_path / "logs"
    recorder = start_recorder(log_dir, endpoint, *extra)
    try:
        path = handshake(bus, log_dir)
        publish_all(bus, messages)
        expected = len(per_tick(messages)) + 1  # at least the first probe too
        wait_until(lambda: sum(r.topic[:9] == "railstep/" for r in recorded(path)) >= expected)
    finally:
        code = stop(recorder)
    stderr = recorder.stderr.read() if recorder.stderr else ""
    assert code == 0, stderr
    return path


# -- tests ---------------------------------------------------------------------------------------


def test_recorder_writes_every_channel_with_its_schema(tmp_path, endpoint, bus):
    sent_live = in_blocks(stream())
    assert {ROBOT_TICKS_KEY, JOINT_COMMANDS_KEY} <= {key for key, _ in sent_live}
    path = record_stream(tmp_path, endpoint, bus, sent_live)
    messages = per_tick(sent_live)  # what the file holds: each tick of a block on its own
    assert path.name.startswith("railstep_") and path.name.endswith("_000.mcap")
    assert is_complete(path)
    with open(path, "rb") as stream_:
        reader = make_reader(stream_)
        summary = reader.get_summary()
        records = list(reader.iter_messages())
    assert summary is not None and summary.chunk_indexes
    assert all(chunk.compression == "zstd" for chunk in summary.chunk_indexes)
    by_topic: dict[str, list] = {}
    for schema, channel, message in records:
        assert channel.message_encoding == "json"
        assert schema is not None and schema.encoding == "jsonschema"
        by_topic.setdefault(channel.topic, []).append((schema, message))
    published = Counter(key for key, _ in messages)
    for key, count in published.items():
        assert key in by_topic, f"no channel for {key}"
        model_ = model_for_key(key)
        schema = by_topic[key][0][0]
        assert schema.name == schema_name(model_)
        assert json.loads(schema.data) == json_schema(model_)
        kept = []
        for _, record in by_topic[key]:
            payload = json.loads(record.data)
            assert schema_errors(payload, json.loads(schema.data)) == []
            message = decode(key, record.data)
            assert record.publish_time == round(message.t * 1e9)
            if not (key == HEARTBEAT_KEY and message.source == "probe"):
                kept.append(message)
        sent = [m for k, m in messages if k == key]
        missing = [m.t for m in sent if m not in kept]
        assert not missing, f"{key}: lost {len(missing)} of {len(sent)}: t={missing[:10]}"
        assert kept == sent, f"{key}: reordered"  # all of them, in order
        assert len(kept) == count
    assert ROBOT_TICKS_KEY not in by_topic and JOINT_COMMANDS_KEY not in by_topic
    # log_time is the receive time (a block's ticks: less their age): increasing per channel
    for key in published:
        times = [record.log_time for _, record in by_topic[key]]
        assert times == sorted(times) and abs(times[-1] / 1e9 - time.time()) < 600

    # Foxglove channels, named and shaped exactly as Foxglove's schemas
    expected = {
        core.TF_TOPIC: FRAME_TRANSFORMS,
        core.SCENE_TOPIC: SCENE_UPDATE,
        core.BODY_TOPIC: SCENE_UPDATE,
        core.LOG_TOPIC: LOG,
    }
    for topic, name in expected.items():
        assert topic in by_topic, topic
        strict = foxglove_schema(name, strict=True)
        for schema, record in by_topic[topic]:
            assert schema.name == name
            assert json.loads(schema.data) == foxglove_schema(name)
            payload = json.loads(record.data)
            assert schema_errors(payload, strict) == [], topic
    logs = [json.loads(r.data) for _, r in by_topic[core.LOG_TOPIC]]
    assert [entry["name"] for entry in logs if entry["name"] == "navigator"] == ["navigator"] * 5
    assert {entry["level"] for entry in logs if entry["name"] == "navigator"} == {3}
    last_scene = json.loads(by_topic[core.SCENE_TOPIC][-1][1].data)
    ids = {entity["id"] for entity in last_scene["entities"]}
    assert {"feet/measured", "footsteps/planned", "com/measured", "target", "rail"} <= ids
    rail = next(e for e in last_scene["entities"] if e["id"] == "rail")["lines"][0]["points"]
    assert [(p["x"], p["y"]) for p in rail] == [(0.0, 0.0), (1.0, 0.5)]  # first COM -> target
    tf = json.loads(by_topic[core.TF_TOPIC][-1][1].data)
    children = {transform["child_frame_id"] for transform in tf["transforms"]}
    assert children == {link.name for link in model.all_links()}
    joint_count = published[JOINT_STATE_KEY]
    assert 0 < len(by_topic[core.TF_TOPIC]) <= joint_count
    # The decoding reader skips the Foxglove channels rather than failing on them.
    railstep_records = sum(len(v) for k, v in by_topic.items() if k.startswith("railstep/"))
    assert len(read_recording(path)) == railstep_records


def _compose(transforms: list[dict], frame: str) -> tuple[np.ndarray, np.ndarray]:
    """World pose of ``frame`` by chaining parent transforms."""
    by_child = {t["child_frame_id"]: t for t in transforms}
    position, rotation = np.zeros(3), np.eye(3)
    chain = []
    while frame != foxglove.WORLD_FRAME:
        chain.append(by_child[frame])
        frame = by_child[frame]["parent_frame_id"]
    for t in reversed(chain):
        q = t["rotation"]
        x, y, z, w = q["x"], q["y"], q["z"], q["w"]
        r = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ]
        )
        v = t["translation"]
        position = position + rotation @ np.array([v["x"], v["y"], v["z"]])
        rotation = rotation @ r
    return position, rotation


def test_frame_transforms_follow_the_projects_fk():
    state = RobotState(
        t=1.0,
        base=(0.3, -0.2, 0.21, 0.05, -0.04, 2.5),
        left_foot=(0.3, -0.15, 0.0, 2.5),
        right_foot=(0.3, -0.25, 0.0, 2.5),
        contacts=Contacts(left=True, right=True),
        cop=None,
        fallen=False,
        step=0,
    )
    angles = [0.1 * (index % 5) - 0.2 for index in range(12)]
    angles[3] = angles[9] = 0.6  # knees bent
    joints = JointState(
        t=1.0, names=model.JOINT_NAMES, positions=tuple(angles), velocities=(0.0,) * 12
    )
    transforms = foxglove.frame_transforms(state, joints, 5)["transforms"]
    assert (
        schema_errors({"transforms": transforms}, foxglove_schema(FRAME_TRANSFORMS, strict=True))
        == []
    )  # noqa: E501
    pelvis_pos, pelvis_rot = np.array(state.base[:3]), foxglove.base_rotation(*state.base[3:])
    for side, q in (("left", angles[:6]), ("right", angles[6:])):
        expected_pos, expected_rot = kinematics.leg_fk(pelvis_pos, pelvis_rot, np.array(q), side)
        position, rotation = _compose(transforms, f"{side}_sole")
        assert np.allclose(position, expected_pos, atol=1e-9)
        assert np.allclose(rotation, expected_rot, atol=1e-9)
    head_pos, _ = _compose(transforms, "head")
    assert np.allclose(head_pos, pelvis_pos)  # the head link frame sits on the pelvis origin
    assert all(math.isclose(t["timestamp"]["nsec"], 5) for t in transforms)


def test_rotation_by_duration_and_size(tmp_path):
    """Pure core: a fake clock drives rotation; every part is a complete, readable file."""
    from services.common.mcap_log import McapLogWriter

    now = [1_765_620_000 * 10**9]
    recorder = core.Recorder(
        tmp_path,
        McapLogWriter,
        policy=core.RotationPolicy(max_bytes=None, max_duration_s=2.0),
        clock_ns=lambda: now[0],
    )
    for step in range(50):
        recorder.on_message(ROBOT_STATE_KEY, robot_state(step))
        now[0] += 100_000_000  # 0.1 s per message: a new part every 20 messages
    files = recorder.close()
    assert [f.name[-9:] for f in files] == ["_000.mcap", "_001.mcap", "_002.mcap"]
    assert len({f.name[:-9] for f in files}) == 1  # one run, one start time in every name
    counts = [len(recorded(f, ROBOT_STATE_KEY)) for f in files]
    assert counts == [20, 20, 10] and all(is_complete(f) for f in files)
    assert all(recorded(f, core.BODY_TOPIC) for f in files)  # each part opens in Foxglove alone

    sized = tmp_path / "sized"
    sized.mkdir()
    recorder = core.Recorder(
        sized,
        lambda path: McapLogWriter(path, compression="none", flush_period_s=0.001),
        policy=core.RotationPolicy(max_bytes=20_000),
        clock_ns=time.time_ns,
        foxglove_channels=False,
    )
    for step in range(400):
        recorder.on_message(ROBOT_STATE_KEY, robot_state(step))
        time.sleep(0.0002)
    files = recorder.close()
    assert len(files) >= 2
    assert sum(len(recorded(f)) for f in files) == 400
    assert all(f.stat().st_size < 20_000 + 30_000 for f in files)  # past the limit by a chunk


def test_recorder_rejects_bad_flags(tmp_path):
    result = railstep("recorder", "--log-dir", str(tmp_path), "--rotate-size-mb", "-1")
    assert result.returncode == 2 and "rotation" in result.stderr
    assert "Traceback" not in result.stderr


def test_foxglove_layout_names_only_recorded_topics_and_fields():
    import re

    from schemas import TOPICS

    layout = json.loads((REPO / "docs/foxglove/railstep-layout.json").read_text())
    panels = layout["configById"]
    known = {topic.key_expr for topic in TOPICS} | set(core.FOXGLOVE_TOPICS)

    def panel_ids(node):
        if isinstance(node, str):
            return {node}
        return panel_ids(node["first"]) | panel_ids(node["second"])

    assert panel_ids(layout["layout"]) == set(panels)  # every panel placed, none missing
    three_d = next(config for name, config in panels.items() if name.startswith("3D!"))
    assert set(three_d["topics"]) <= known and core.SCENE_TOPIC in three_d["topics"]
    assert three_d["followTf"] in {link.name for link in model.all_links()}
    paths = [p["value"] for c in panels.values() for p in c.get("paths", [])]
    assert paths
    for path in paths:
        match = re.fullmatch(r'"([^"]+)"\.(\w+)(?:\[(\d+)\])?', path)
        assert match, path
        topic, field, index = match.groups()
        model_ = model_for_key(topic)
        assert field in model_.model_fields, path
        if index is not None:
            sample = {ROBOT_STATE_KEY: robot_state(0), JOINT_STATE_KEY: joint_state(0)}.get(
                topic, JointCommand(t=0, names=model.JOINT_NAMES, positions=STANDING, seq=0)
            )
            assert int(index) < len(getattr(sample, field)), path
    logs = next(config for name, config in panels.items() if name.startswith("RosOut!"))
    assert logs["topicToRender"] == core.LOG_TOPIC


def test_recorder_rotates_by_duration_and_finishes_on_sigint(tmp_path, endpoint, bus):
    log_dir = tmp_path / "logs"
    recorder = start_recorder(log_dir, endpoint, "--rotate-duration-s", "0.4", "--no-foxglove")
    try:
        handshake(bus, log_dir)
        deadline = time.monotonic() + 1.0
        step = 0
        while time.monotonic() < deadline:  # blocks of one tick, as a robot at shutdown
            bus.publish(ROBOT_TICKS_KEY, one_tick(robot_state(step)))
            step += 1
            time.sleep(0.005)

        def all_on_disk() -> bool:
            files = sorted(log_dir.glob("*.mcap"))
            return sum(len(recorded(f, ROBOT_STATE_KEY)) for f in files) >= step

        wait_until(all_on_disk)
    finally:
        code = stop(recorder, signal.SIGINT)
    assert code == 0, recorder.stderr.read() if recorder.stderr else ""
    files = sorted(log_dir.glob("*.mcap"))
    assert len(files) >= 3, files  # 1 s of stream plus the handshake, 0.4 s per part
    assert len({f.name[:-9] for f in files}) == 1  # one run: one start time, parts 000, 001...
    assert all(is_complete(f) for f in files)  # the last one finished by SIGINT
    states = [r for f in files for r in recorded(f, ROBOT_STATE_KEY)]
    assert len(states) == step
    assert all(not recorded(f, core.SCENE_TOPIC) for f in files)  # --no-foxglove


def test_rail_stance_outlines_follow_the_rail():
    edges = foxglove.rail_stance_edges(((0.0, 0.0), (0.0, 0.5)))  # heading +y
    assert len(edges) == 6 * 2 * 8  # stances at 0, 0.1, ... 0.5 m; two soles; 4 edges each
    xs = [x for x, _ in edges]
    # facing +y, the left sole sits at -x: p_fc's lateral offset turned with the rail
    assert min(xs) == pytest.approx(-model.ROBOT_P_FC[1] - model.FOOT_WIDTH / 2)
    assert max(xs) == pytest.approx(model.ROBOT_P_FC[1] + model.FOOT_WIDTH / 2)
    ys = [y for _, y in edges]
    assert min(ys) == pytest.approx(-model.FOOT_LENGTH / 2)
    assert max(ys) == pytest.approx(0.5 + model.FOOT_LENGTH / 2)


def test_recorder_under_a_prefix_records_only_that_tree(tmp_path, endpoint, bus):
    log_dir = tmp_path / "logs"
    recorder = start_recorder(log_dir, endpoint, "--prefix", "replay", "--no-foxglove")
    try:
        with open_client_bus(endpoint, prefix="replay") as replayed:
            path = handshake(replayed, log_dir)
            for step in range(20):
                bus.publish(ROBOT_STATE_KEY, robot_state(step, x=5.0))  # live: not recorded
                replayed.publish(ROBOT_STATE_KEY, robot_state(step))
                time.sleep(0.002)
            assert wait_until(lambda: len(recorded(path, ROBOT_STATE_KEY)) >= 20)
            time.sleep(0.6)  # a live message recorded by mistake would be on disk by now
    finally:
        assert stop(recorder) == 0
    records = recorded(path, ROBOT_STATE_KEY)  # stored under the canonical key
    assert [decode(ROBOT_STATE_KEY, r.data) for r in records] == [robot_state(s) for s in range(20)]


def test_the_scene_draws_the_rail_the_navigator_published():
    from schemas import PLAN_KEY, NavigatorPlan, PlannedRail

    deriver = core.FoxgloveDeriver()
    deriver.on_message(MILESTONE_KEY, milestone(1), 1_000)
    assert deriver.rail == ((0.05, 0.0), (1.0, 0.5))  # no plan yet: first COM -> target
    rail = PlannedRail(
        i=2, start=(0.1, 0.0, 0.0), goal=(0.3, 0.2, 0.0), s=0.5, p_fc=(0.0, 0.044), theta_fb=0.0
    )
    plan = NavigatorPlan(t=1.0, steps=(), rail=rail, landing_area=None, command="steer")
    derived = deriver.on_message(PLAN_KEY, plan, 2_000)
    assert deriver.rail == ((0.1, 0.0), (0.3, 0.2))
    assert [d.topic for d in derived] == [core.SCENE_TOPIC]
    deriver.on_message(MILESTONE_KEY, milestone(2), 3_000)
    assert deriver.rail == ((0.1, 0.0), (0.3, 0.2))  # the published one stands
