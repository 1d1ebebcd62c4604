"""The recorder's cheap path for blocks (issue 16): per-tick JSON cut from the block's payload
(services.recorder.block_json) and messages appended to mcap's chunk directly
(services.common.mcap_log.ChunkAppender). Real pydantic, real mcap, real files.

- For the publishers' own encoding the slices are byte for byte what encoding each per-tick
  message again gives; any other form of a valid block (whitespace, duplicate keys, other key
  order) is not sliced, and the recorder encodes the validated messages instead.
- ChunkAppender writes files identical to mcap's add_message, chunk rollovers included.
- A recording of blocks holds the same per-tick messages whether the recorder was given the
  payload or not, each valid against its channel's JSON Schema.
"""

from __future__ import annotations

import json
import random
from pathlib import Path

import pytest
from jsonschema import Draft202012Validator
from mcap.reader import make_reader
from mcap.writer import Writer

from bench.bench_recorder_cpu import synthetic_blocks
from schemas import (
    JOINT_COMMAND_KEY,
    JOINT_COMMANDS_KEY,
    JOINT_STATE_KEY,
    ROBOT_STATE_KEY,
    ROBOT_TICKS_KEY,
)
from schemas.registry import decode
from services.common.mcap_log import ChunkAppender, McapLogWriter, read_recording
from services.recorder.block_json import SLICEABLE, slice_joint_commands, slice_robot_ticks
from services.recorder.core import BODY_TOPIC, SCENE_TOPIC, TF_TOPIC, FoxgloveDeriver, Recorder

BLOCKS = synthetic_blocks(6)


def test_the_sliced_ticks_are_what_encoding_them_again_gives():
    assert SLICEABLE
    for robot_payload, command_payload in BLOCKS:
        robot = decode(ROBOT_TICKS_KEY, robot_payload)
        commands = decode(JOINT_COMMANDS_KEY, command_payload)
        stamps = [tick.state.t for tick in robot.ticks]
        assert slice_robot_ticks(robot_payload, stamps) == [
            (tick.state.model_dump_json().encode(), tick.joint_state().model_dump_json().encode())
            for tick in robot.ticks
        ]
        assert slice_joint_commands(command_payload, len(commands.ticks)) == [
            tick.command.model_dump_json().encode() for tick in commands.ticks
        ]


def other_forms(payload: bytes) -> dict[str, bytes]:
    """``payload`` (a block) written otherwise, each still a valid block of the same ticks."""
    body = json.loads(payload)
    tick_key = "state" if "state" in body["ticks"][0] else "command"
    spaced = json.dumps(body).encode()
    reordered = json.dumps({"ticks": body["ticks"], "t": body["t"]}, separators=(",", ":"))
    first = json.dumps(body["ticks"][0], separators=(",", ":"))
    twice = first[:-1] + "," + json.dumps({tick_key: body["ticks"][0][tick_key]})[1:]
    compact = json.dumps(body, separators=(",", ":"))
    return {
        "spaced": spaced,
        "reordered": reordered.encode(),
        "duplicate tick key": compact.replace(first, twice.replace(" ", ""), 1).encode(),
        "duplicate t in a tick": compact.replace('{"t":', '{"t":99.0,"t":', 2).encode(),
    }


def test_a_block_of_another_form_is_not_sliced():
    robot_payload, command_payload = BLOCKS[0]
    robot = decode(ROBOT_TICKS_KEY, robot_payload)
    stamps = [tick.state.t for tick in robot.ticks]
    for what, payload in other_forms(robot_payload).items():
        decode(ROBOT_TICKS_KEY, payload)  # still a valid block
        assert slice_robot_ticks(payload, stamps) is None, what
    for what, payload in other_forms(command_payload).items():
        if what == "duplicate t in a tick":
            continue  # the command's JSON is taken whole: a duplicate inside it parses the same
        decode(JOINT_COMMANDS_KEY, payload)
        assert slice_joint_commands(payload, len(robot.ticks)) is None, what


def write_both_ways(directory: Path, chunk_size: int) -> tuple[bytes, bytes]:
    """The same messages written by add_message and by ChunkAppender: both files' bytes."""
    rng = random.Random(3)
    messages = [
        (1 + k % 3, k, 10**6 + k * 997 - k % 5 * 3000, k * 5, rng.randbytes(rng.randint(0, 900)))
        for k in range(400)
    ]  # log times out of order now and then, as a block's ticks after another channel's
    out = []
    for appending in (False, True):
        path = directory / f"{appending}.mcap"
        with path.open("wb") as stream:
            writer = Writer(stream, chunk_size=chunk_size)
            writer.start(profile="", library="test")
            schema = writer.register_schema("s", "jsonschema", b"{}")
            for channel in range(3):
                writer.register_channel(f"c{channel}", "json", schema)
            appender = ChunkAppender(writer)
            assert appender.available
            for start in range(0, len(messages), 7):
                batch = messages[start : start + 7]
                if appending:
                    appender.add(batch)
                else:
                    for channel, sequence, log_time, publish_time, data in batch:
                        writer.add_message(channel, log_time, data, publish_time, sequence)
                if start % 70 == 0:
                    writer.flush()
            writer.finish()
        out.append(path.read_bytes())
    return out[0], out[1]


@pytest.mark.parametrize("chunk_size", [4096, 1024 * 1024])
def test_the_chunk_appender_writes_what_add_message_writes(tmp_path, chunk_size):
    by_add_message, by_appender = write_both_ways(tmp_path, chunk_size)
    assert by_appender == by_add_message


def record_blocks(directory: Path, with_payload: bool) -> Path:
    directory.mkdir()
    recorder = Recorder(directory, McapLogWriter, clock_ns=lambda: 10**18)
    now = 10**18
    for robot_payload, command_payload in BLOCKS:
        now += 10_000_000
        for key, payload in (
            (ROBOT_TICKS_KEY, robot_payload),
            (JOINT_COMMANDS_KEY, command_payload),
        ):
            recorder.record(key, decode(key, payload), now, payload if with_payload else None)
    (path,) = recorder.close()
    return path


def test_a_recording_of_blocks_is_the_same_cut_from_the_payload_or_encoded(tmp_path):
    paths = [record_blocks(tmp_path / str(flag), flag) for flag in (False, True)]
    records = [
        [(r.key, r.message, r.log_time_ns, r.publish_time_ns) for r in read_recording(path)]
        for path in paths
    ]
    assert records[0] == records[1]
    per_tick = [r for r in records[1] if r[0] in (ROBOT_STATE_KEY, JOINT_STATE_KEY)]
    assert len(per_tick) == 2 * 10 * len(BLOCKS)
    assert sum(r[0] == JOINT_COMMAND_KEY for r in records[1]) == 10 * len(BLOCKS)
    with paths[1].open("rb") as stream:  # every message valid against its channel's schema
        reader = make_reader(stream)
        for schema, channel, message in reader.iter_messages():
            errors = list(Draft202012Validator(json.loads(schema.data)).iter_errors(
                json.loads(message.data)))  # fmt: skip
            assert errors == [], (channel.topic, errors[:1])


def test_the_derivers_block_path_gives_what_tick_by_tick_gives():
    """FoxgloveDeriver.on_robot_ticks skips the ticks where nothing is due: the Foxglove
    messages are those of on_state and on_joints called for every tick, a clock step back
    included."""
    by_block, by_tick = FoxgloveDeriver(), FoxgloveDeriver()
    out_block, out_tick = [], []
    now = 10**18
    for index, (robot_payload, _) in enumerate(BLOCKS * 8):
        ticks = decode(ROBOT_TICKS_KEY, robot_payload).ticks
        if index == 20:
            now -= 3_000_000_000  # NTP steps the clock back
        times = []
        for _ in ticks:
            now += 4_000_000
            times.append((now, now + 1))
        out_block += by_block.on_robot_ticks(ticks, times)
        for tick, (state_ns, joints_ns) in zip(ticks, times, strict=True):
            out_tick += by_tick.on_state(tick.state, state_ns)
            out_tick += by_tick.on_joints(tick, joints_ns)
    assert out_block == out_tick
    assert {derived.topic for derived in out_block} == {TF_TOPIC, SCENE_TOPIC, BODY_TOPIC}
