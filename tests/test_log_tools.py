"""`railstep log info|recover|export|plot`, on recordings written here and by a recorder killed
with -9 mid-stream (then replayed, whole and recovered)."""

from __future__ import annotations

import csv
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from mcap.reader import NonSeekingReader

from schemas import MCAP_FLUSH_PERIOD_S, ROBOT_STATE_KEY, ROBOT_TICKS_KEY
from services.common.bus import ZenohBus
from services.common.mcap_log import McapLogWriter, is_complete, read_recording
from services.recorder import core
from tests.test_bus import PATIENCE_S, wait_until
from tests.test_recorder import (
    REPO,
    client_flags,
    handshake,
    one_tick,
    railstep,
    recorded,
    robot_state,
    start_recorder,
    stream,
)
from tests.test_replay import TimedInbox


@pytest.fixture
def run_file(tmp_path) -> Path:
    """A finished recording of the whole stream, Foxglove channels included."""
    clock = iter(range(1_800_000_000 * 10**9, 1_900_000_000 * 10**9, 5_000_000))
    recorder = core.Recorder(tmp_path, McapLogWriter, clock_ns=lambda: next(clock))
    for key, message in stream():
        recorder.on_message(key, message)
    (path,) = recorder.close()
    return path


def test_info_reports_topics_counts_rates_and_clean_close(run_file):
    result = railstep("log", "info", str(run_file))
    assert result.returncode == 0, result.stderr
    out = result.stdout
    assert "closed cleanly: yes" in out
    messages = stream()
    robot_states = sum(1 for key, _ in messages if key == ROBOT_STATE_KEY)
    line = next(x for x in out.splitlines() if x.startswith(ROBOT_STATE_KEY + " "))
    _, schema, count, rate = line.split()
    assert schema == "railstep.RobotState" and int(count) == robot_states
    duration = float(next(x for x in out.splitlines() if x.startswith("duration:")).split()[1])
    assert float(rate) == pytest.approx(robot_states / duration, rel=0.01)
    for name in ("foxglove.FrameTransforms", "foxglove.SceneUpdate", "foxglove.Log"):
        assert name in out


def exported(run_file: Path, out: Path, key: str) -> tuple[list[dict[str, str]], list]:
    """``railstep log export`` of ``key`` to the CSV ``out``: its rows, and the messages of
    ``key`` the run file was written from (one row each)."""
    result = railstep("log", "export", str(run_file), "--topic", key, "--csv", str(out))
    assert result.returncode == 0, result.stderr
    with open(out, newline="") as stream_:
        rows = list(csv.DictReader(stream_))
    messages = [m for k, m in stream() if k == key]
    assert len(rows) == len(messages)
    return rows, messages


def test_export_flattens_fields_into_columns(run_file, tmp_path):
    rows, states = exported(run_file, tmp_path / "state.csv", ROBOT_STATE_KEY)
    assert list(rows[0])[:4] == ["log_time_ns", "publish_time_ns", "t", "base.0"]
    assert "cop" not in rows[0] and "cop.0" in rows[0]  # a null array is empty cells
    for row, state in zip(rows, states, strict=True):
        assert float(row["t"]) == state.t
        assert [float(row[f"base.{i}"]) for i in range(6)] == list(state.base)
        assert row["contacts.right"] == ("true" if state.contacts.right else "false")
        assert row["cop.0"] == ("" if state.cop is None else repr(state.cop[0]))
        assert int(row["step"]) == state.step
        assert int(row["publish_time_ns"]) == round(state.t * 1e9)


def test_export_names_joint_columns_by_joint(run_file, tmp_path):
    from robot_sim.model import JOINT_NAMES
    from schemas import JOINT_STATE_KEY

    rows, states = exported(run_file, tmp_path / "joints.csv", JOINT_STATE_KEY)
    columns = list(rows[0])
    assert [c for c in columns if c.startswith("positions.")] == [
        f"positions.{name}" for name in JOINT_NAMES
    ]
    assert not any(c.startswith("names") or c == "positions.0" for c in columns)
    for row, state in zip(rows, states, strict=True):
        by_name = dict(zip(state.names, state.velocities, strict=True))
        assert [float(row[f"velocities.{n}"]) for n in JOINT_NAMES] == [
            by_name[n] for n in JOINT_NAMES
        ]


def test_info_shows_what_mcap_info_shows(tmp_path):
    from services.common.mcap_log import Attachment

    path = tmp_path / "run.mcap"
    metadata = {"railstep.run": {"railstep_version": "9.9", "command": '["x"]'}}
    attachment = Attachment("robot.urdf", "application/xml", b"<robot/>")
    with McapLogWriter(path, compression="lz4", metadata=metadata, attachments=[attachment]) as w:
        for key, message in stream():
            w.write(key, message, log_time_ns=1)
        w.flush()
        w.write(key, message, log_time_ns=2)
    out = railstep("log", "info", str(path)).stdout
    assert "library:        railstep" in out
    assert "chunks:         2 (lz4: 2)" in out
    assert "encodings:      json" in out
    assert "railstep.run:" in out and "railstep_version: 9.9" in out
    assert "robot.urdf  application/xml  8 bytes" in out


def test_info_on_a_file_being_recorded_says_so(tmp_path):
    path = tmp_path / "live.mcap"
    with McapLogWriter(path) as writer:
        for key, message in stream()[:50]:
            writer.write(key, message, log_time_ns=1)
        writer.flush()
        out = railstep("log", "info", str(path)).stdout
        assert "closed cleanly: no: being recorded" in out and "cut short" not in out
        assert "messages:       50" in out
    assert "closed cleanly: yes" in railstep("log", "info", str(path)).stdout


def test_plot_draws_a_png(run_file, tmp_path):
    out = tmp_path / "footsteps.png"
    result = railstep("log", "plot", str(run_file), "-o", str(out))
    assert result.returncode == 0, result.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000
    assert "10 planned steps" in result.stdout


def test_bad_input_is_exit_2_and_one_line(run_file, tmp_path):
    not_mcap = tmp_path / "notes.mcap"
    not_mcap.write_text("not a recording")
    empty_run = tmp_path / "empty.mcap"
    McapLogWriter(empty_run).close()
    cases = [
        (["info", str(tmp_path / "missing.mcap")], "no such file"),
        (["info", str(not_mcap)], "not an MCAP file"),
        (["info", str(tmp_path)], "directory"),
        (["recover", str(not_mcap), "-o", str(tmp_path / "x.mcap")], "not an MCAP file"),
        (["recover", str(run_file), "-o", str(run_file)], "must not be the input"),
        (["export", str(run_file), "--topic", "railstep/nope", "--csv", "-"], "no topic"),
        (["export", str(not_mcap), "--topic", ROBOT_STATE_KEY, "--csv", "-"], "not an MCAP"),
        (["plot", str(empty_run), "-o", str(tmp_path / "x.png")], "to plot"),
        (["plot", str(run_file), "-o", str(tmp_path / "no" / "dir.png")], "cannot write"),
    ]
    for args, expected in cases:
        result = railstep("log", *args)
        assert result.returncode == 2, (args, result.stderr)
        assert result.stderr.count("\n") == 1 and expected in result.stderr, result.stderr
        assert "Traceback" not in result.stderr
    assert not (tmp_path / "x.mcap").exists()


def test_recover_any_cut_gives_a_valid_prefix(run_file, tmp_path):
    """Cut a file with many small chunks anywhere: the recovered file is valid and indexed,
    and holds the messages of every complete chunk before the cut, in order."""
    from services.common.mcap_recover import recover

    path = tmp_path / "chunky.mcap"
    writer = McapLogWriter(path, flush_period_s=3600)
    for step in range(200):
        writer.write(ROBOT_STATE_KEY, robot_state(step))
        if step % 10 == 9:
            writer.flush()  # one chunk per 10 messages
    data = path.read_bytes()  # before close: what a kill -9 would leave
    writer.close()
    previous = -1
    for length in range(0, len(data) + 1, max(1, len(data) // 37)):
        cut = tmp_path / "cut.mcap"
        cut.write_bytes(data[:length])
        fixed = tmp_path / "fixed.mcap"
        result = recover(cut, fixed)
        assert is_complete(fixed)
        with open(fixed, "rb") as stream_:
            linear = list(NonSeekingReader(stream_, validate_crcs=True).iter_messages())
        messages = [m.message for m in read_recording(fixed)]
        assert messages == [robot_state(s) for s in range(len(messages))]
        assert len(messages) % 10 == 0 and result.messages == len(messages) == len(linear)
        assert len(messages) >= previous
        previous = len(messages)
    assert previous == 200


@contextmanager
def recorder_peer(tmp_path: Path) -> Iterator[tuple[str, Path, ZenohBus]]:
    """A free loopback endpoint, the log directory (below ``tmp_path``) for recorders started
    on it, and the test's peer bus listening there (the recorders are its clients)."""
    from tests.test_bus import free_tcp_endpoint
    from tests.test_recorder import open_test_bus

    endpoint = free_tcp_endpoint()
    with open_test_bus(endpoint) as bus:
        yield endpoint, tmp_path / "logs", bus


@contextmanager
def publishing_ticks(bus: ZenohBus) -> Iterator[list[tuple[float, int]]]:
    """Publish a one-tick block of ``robot_state(step)`` stamped with the wall time every 5 ms
    (200 Hz) from a thread until the block ends; yields the (wall time s, step) of each sent."""
    published: list[tuple[float, int]] = []
    stop = threading.Event()

    def publish() -> None:
        step = 0
        while not stop.is_set():
            now = time.time()
            bus.publish(ROBOT_TICKS_KEY, one_tick(robot_state(step, t=now)))
            published.append((now, step))
            step += 1
            time.sleep(0.005)

    publisher = threading.Thread(target=publish)
    publisher.start()
    try:
        yield published
    finally:
        stop.set()
        publisher.join()


def test_kill_9_recorder_then_info_recover_and_replay(tmp_path):
    from tests.test_recorder import open_client_bus

    with recorder_peer(tmp_path) as (endpoint, log_dir, bus):
        recorder = start_recorder(log_dir, endpoint)
        try:
            path = handshake(bus, log_dir)
            with publishing_ticks(bus) as published:
                time.sleep(1.5)
                killed_at = time.time()
                recorder.send_signal(signal.SIGKILL)
                recorder.wait(timeout=PATIENCE_S)
        finally:
            if recorder.poll() is None:
                recorder.kill()
        assert recorder.returncode == -signal.SIGKILL
        assert not is_complete(path)

        info = railstep("log", "info", str(path))
        assert info.returncode == 0, info.stderr
        assert "closed cleanly: NO: cut short" in info.stdout
        assert "robot.urdf  application/xml" in info.stdout  # written at the start, kept

        fixed = tmp_path / "fixed.mcap"
        result = railstep("log", "recover", str(path), "-o", str(fixed))
        assert result.returncode == 0, result.stderr
        assert is_complete(fixed)
        with open(fixed, "rb") as stream_:
            assert sum(1 for _ in NonSeekingReader(stream_, validate_crcs=True).iter_messages())
        kept = [r.message for r in read_recording(fixed, keys=[ROBOT_STATE_KEY])]
        steps = [round(m.base[0] * 1000) for m in kept]  # robot_state(step) puts it there
        assert steps == list(range(len(steps)))  # in order, nothing missing before the cut
        assert [robot_state(s, t=m.t) for s, m in zip(steps, kept, strict=True)] == kept
        sent_before = [step for wall, step in published if wall < killed_at - MCAP_FLUSH_PERIOD_S]
        assert set(sent_before) <= set(steps), "lost more than one flush period"
        lost_s = killed_at - max(m.t for m in kept)
        print(f"kill -9: {len(kept)} of {len(published)} states kept, last {lost_s:.3f} s lost")
        assert lost_s <= MCAP_FLUSH_PERIOD_S
        assert recorded(fixed, core.TF_TOPIC) and recorded(fixed, core.BODY_TOPIC)  # joints too
        assert "closed cleanly: yes" in railstep("log", "info", str(fixed)).stdout

        # replay works on both, the cut one through linear reading (and says so)
        inbox = TimedInbox()
        with open_client_bus(endpoint, prefix="replay") as replayed:
            replayed.subscribe("railstep/robot/**", inbox)
            for source in (path, fixed):
                inbox.clear()
                process = subprocess.run(
                    [sys.executable, "-m", "operator_cli.cli", "replay", str(source),
                     "--rate", "4", "--topics", ROBOT_STATE_KEY, *client_flags(endpoint)],
                    cwd=REPO, capture_output=True, text=True, timeout=60,
                    stdin=subprocess.DEVNULL,
                )  # fmt: skip
                assert process.returncode == 0, process.stderr
                assert ("not closed cleanly" in process.stderr) == (source == path)
                assert wait_until(lambda: len(inbox.of(ROBOT_STATE_KEY)) >= len(kept), 5)
                assert [m for _, m in inbox.of(ROBOT_STATE_KEY)] == kept


def test_next_recorder_recovers_the_file_a_killed_one_left(tmp_path):
    from mcap.reader import SeekingReader

    from tests.test_recorder import stop

    with recorder_peer(tmp_path) as (endpoint, log_dir, bus):
        first = start_recorder(log_dir, endpoint)
        try:
            cut = handshake(bus, log_dir)
            for step in range(400):
                bus.publish(ROBOT_TICKS_KEY, one_tick(robot_state(step)))
                time.sleep(0.002)
            time.sleep(2 * MCAP_FLUSH_PERIOD_S)
        finally:
            first.kill()
            first.wait()
        assert not is_complete(cut)
        linear_before = len(read_recording(cut))
        second = start_recorder(log_dir, endpoint)
        try:
            assert wait_until(lambda: is_complete(cut), PATIENCE_S), "the cut file stayed cut"
            assert wait_until(lambda: len(list(log_dir.glob("*.mcap"))) == 2, PATIENCE_S)
        finally:
            assert stop(second) == 0
        stderr = second.stderr.read() if second.stderr else ""
    assert f"recovered {cut}" in stderr, stderr
    with open(cut, "rb") as stream_:
        reader = SeekingReader(stream_, validate_crcs=True)  # the standard reader, indexed
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        names = {record.name for record in reader.iter_metadata()}
        assert {"railstep.run", "railstep.robot"} <= names
        assert [a.name for a in summary.attachment_indexes] == ["robot.urdf"]
    assert len(read_recording(cut)) == linear_before >= 400
    assert not list(log_dir.glob("*.recovered"))
