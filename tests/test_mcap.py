"""MCAP recordings: what is written reads back, schemas included, and survives kill -9."""

import json
import signal
import struct
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import pytest
from mcap.reader import NonSeekingReader, make_reader

from schemas import (
    JOINT_COMMAND_KEY,
    JOINT_NAMES,
    MILESTONE_KEY,
    ROBOT_STATE_KEY,
    Contacts,
    JointCommand,
    LogRecord,
    MessageError,
    Milestone,
    RobotState,
    json_schema,
    log_key,
)
from services.common.errors import RecordingError
from services.common.mcap_log import (
    MCAP_MAGIC,
    McapLogWriter,
    is_complete,
    iter_recording,
    read_recording,
    seconds_to_ns,
)
from tests import messages

REPO = Path(__file__).resolve().parents[1]
NAMES = JOINT_NAMES


def robot_state(step: int) -> RobotState:
    return RobotState(
        t=step * 0.01,
        base=(0.0, 0.0, 0.8, 0.0, 0.0, 0.001 * step),
        left_foot=(0.0, 0.1, 0.0, 0.0),
        right_foot=(0.0, -0.1, 0.0, 0.0),
        contacts=Contacts(left=True, right=step % 2 == 0),
        cop=None if step % 3 else (0.01, 0.0),
        fallen=False,
        step=step,
    )


def milestone(index: int) -> Milestone:
    return messages.milestone(
        index,
        t=index * 0.5,
        swing="left" if index % 2 else "right",
        left=(0.1 * index, 0.1, 0.0),
        right=(0.1 * index, -0.1, 0.0),
        com=(0.1 * index, 0.0, 0.0),
        target=(2.0, 0.0, 0.0),
    )


def run(count: int) -> list[tuple[str, object, int]]:
    """A little run: robot states, joint commands, milestones and logs, with log times."""
    written = []
    for step in range(count):
        log_time = 1_000_000_000 + step * 5_000_000
        written.append((ROBOT_STATE_KEY, robot_state(step), log_time))
        command = JointCommand(t=step * 0.005, names=NAMES, positions=[0.01 * step] * 12, seq=step)
        written.append((JOINT_COMMAND_KEY, command, log_time + 1))
        if step % 10 == 0:
            written.append((MILESTONE_KEY, milestone(step // 10), log_time + 2))
            record = LogRecord(t=step * 0.01, level="info", service="navigator", message="step")
            written.append((log_key("navigator"), record, log_time + 3))
    return written


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_written_file_reads_back_whole(tmp_path, compression):
    path = tmp_path / "run.mcap"
    written = run(300)
    metadata = {"railstep": {"scenario": "test"}}
    with McapLogWriter(path, compression=compression, metadata=metadata) as writer:
        for key, message, log_time in written:
            writer.write(key, message, log_time_ns=log_time)
        assert writer.message_count == len(written)
    assert is_complete(path)
    read = read_recording(path)
    assert [(r.key, r.message, r.log_time_ns) for r in read] == written
    assert all(r.publish_time_ns == seconds_to_ns(r.message.t) for r in read)
    robot_only = list(iter_recording(path, keys=[ROBOT_STATE_KEY]))
    assert [r.message for r in robot_only] == [m for k, m, _ in written if k == ROBOT_STATE_KEY]


def test_file_is_valid_mcap_with_json_schemas(tmp_path):
    path = tmp_path / "run.mcap"
    written = run(50)
    with McapLogWriter(path) as writer:
        for key, message, log_time in written:
            writer.write(key, message, log_time_ns=log_time)
    with open(path, "rb") as stream:
        # A linear pass with CRCs checked, to the footer and closing magic.
        assert sum(1 for _ in NonSeekingReader(stream, validate_crcs=True).iter_messages()) == len(
            written
        )
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert reader.get_header().library == "railstep"
        metadata = list(reader.iter_metadata())
    assert summary is not None
    assert summary.statistics.message_count == len(written)
    assert summary.chunk_indexes and all(c.compression == "zstd" for c in summary.chunk_indexes)
    channels = {channel.topic: channel for channel in summary.channels.values()}
    assert set(channels) == {key for key, _, _ in written}  # one channel per key
    for key, message, _ in written:
        channel = channels[key]
        schema = summary.schemas[channel.schema_id]
        assert channel.message_encoding == "json"
        assert schema.encoding == "jsonschema"
        assert schema.name == f"railstep.{type(message).__name__}"
        assert json.loads(schema.data) == json_schema(type(message))
    assert metadata == []


def test_wrong_model_for_key_is_refused(tmp_path):
    with McapLogWriter(tmp_path / "x.mcap") as writer, pytest.raises(MessageError):
        writer.write(ROBOT_STATE_KEY, milestone(0))
    with pytest.raises(RecordingError):
        writer.write(MILESTONE_KEY, milestone(0))  # closed


def test_missing_file_is_an_error_not_an_empty_recording(tmp_path):
    with pytest.raises(RecordingError):
        read_recording(tmp_path / "nothing.mcap")


def test_unfinished_file_reads_up_to_last_flush(tmp_path):
    path = tmp_path / "cut.mcap"
    writer = McapLogWriter(path, flush_period_s=3600)
    for step in range(100):
        writer.write(ROBOT_STATE_KEY, robot_state(step))
    writer.flush()
    for step in range(100, 150):
        writer.write(ROBOT_STATE_KEY, robot_state(step))  # never flushed
    cut = path.read_bytes()
    writer.close()
    (tmp_path / "copy.mcap").write_bytes(cut)
    assert not is_complete(tmp_path / "copy.mcap")
    assert [r.message.step for r in read_recording(tmp_path / "copy.mcap")] == list(range(100))
    for length in range(0, len(cut), 37):  # cut anywhere: a prefix of what was flushed, no error
        (tmp_path / "cut_short.mcap").write_bytes(cut[:length])
        steps = [r.message.step for r in read_recording(tmp_path / "cut_short.mcap")]
        assert steps == list(range(len(steps)))
    assert [r.message.step for r in read_recording(path)] == list(range(150))


@pytest.mark.parametrize("magic_at_end", [False, True])
def test_a_cut_file_whose_last_bytes_look_like_a_footer_is_unfinished(tmp_path, magic_at_end):
    """Any bytes can end a cut file: here a footer record pointing its summary at an offset no
    file has (seeking there raised EINVAL from inside is_complete)."""
    path = tmp_path / "cut.mcap"
    writer = McapLogWriter(path, flush_period_s=3600)
    for step in range(20):
        writer.write(ROBOT_STATE_KEY, robot_state(step))
    writer.flush()
    flushed = path.read_bytes()
    writer.close()
    footer = struct.pack("<BQQQI", 0x02, 20, 2**63 + 1, 0, 0)  # opcode, length, start, offset, crc
    tail = MCAP_MAGIC if magic_at_end else bytes(len(MCAP_MAGIC))
    (tmp_path / "odd.mcap").write_bytes(flushed + footer + tail)
    assert not is_complete(tmp_path / "odd.mcap")
    assert [r.message.step for r in read_recording(tmp_path / "odd.mcap")] == list(range(20))
    for length in range(0, 2 * len(MCAP_MAGIC) + 40):  # the magic alone, and just past it
        (tmp_path / "short.mcap").write_bytes(flushed[:length])
        assert not is_complete(tmp_path / "short.mcap")
        assert read_recording(tmp_path / "short.mcap") == []


CHILD = textwrap.dedent(
    """
    import sys, time
    from schemas import ROBOT_STATE_KEY
    from services.common.mcap_log import McapLogWriter
    from tests.test_mcap import robot_state

    writer = McapLogWriter(sys.argv[1])
    reported = 0
    step = 0
    while True:
        writer.write(ROBOT_STATE_KEY, robot_state(step))
        step += 1
        if writer.flushed_message_count != reported:
            reported = writer.flushed_message_count
            print(reported, flush=True)
        time.sleep(0.0005)
    """
)


def test_writer_killed_with_sigkill_keeps_flushed_messages(tmp_path):
    """The writer flushes on its own timer; a kill -9 loses at most the last period."""
    path = tmp_path / "killed.mcap"
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(path)],
        cwd=REPO,
        stdout=subprocess.PIPE,
        text=True,
    )
    flushed: list[int] = []
    # Safety net: a writer that never flushes would leave this test reading stdout forever.
    watchdog = threading.Timer(30, child.kill)
    watchdog.start()
    try:
        assert child.stdout is not None
        for line in child.stdout:
            flushed.append(int(line))
            if len(flushed) == 2:
                break
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=30)
        watchdog.cancel()
    assert child.returncode == -signal.SIGKILL
    assert len(flushed) == 2, "the writer never flushed by itself"
    assert not is_complete(path)
    steps = [r.message.step for r in read_recording(path)]
    assert len(steps) >= flushed[-1]
    assert steps == list(range(len(steps)))


def test_idle_writer_flushes_on_its_own(tmp_path):
    """One message and silence: the timer, not the next write, puts it on disk."""
    import time

    path = tmp_path / "idle.mcap"
    with McapLogWriter(path, flush_period_s=0.05) as writer:
        writer.write(MILESTONE_KEY, milestone(0))
        deadline = time.monotonic() + 15  # safety net only
        while writer.flushed_message_count < 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert writer.flushed_message_count == 1
        assert [r.message for r in read_recording(path)] == [milestone(0)]


def test_concurrent_writers_lose_nothing(tmp_path):
    path = tmp_path / "threads.mcap"
    with McapLogWriter(path, flush_period_s=0.01) as writer:

        def write_steps(first: int) -> None:
            for step in range(first, first + 300):
                writer.write(ROBOT_STATE_KEY, robot_state(step))

        threads = [threading.Thread(target=write_steps, args=(k * 1000,)) for k in range(4)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
    steps = [r.message.step for r in read_recording(path)]
    assert sorted(steps) == [k * 1000 + i for k in range(4) for i in range(300)]
    for k in range(4):  # each thread's messages stay in its order
        own = [step for step in steps if step // 1000 == k]
        assert own == sorted(own)
