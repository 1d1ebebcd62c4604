"""The recorder's blocks (contract v2, issue 16) on real zenoh, real processes, real MCAP.

- The robot's feed on a real bus: every tick, in blocks of ROBOT_TICKS_PER_BLOCK, the rest
  flushed at close; a recorder refuses bad blocks with a clear log line and records none of
  their ticks.
- A real robot (PyBullet), pattern generator, navigator and recorder walking: the MCAP holds
  every tick's robot state, joint state and joint command, as per-tick messages.
- A recording of the old format (joint names in every message) still loads, replays and
  exports.
"""

from __future__ import annotations

import csv
import json
import re
import signal
import statistics
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from robot_sim.kinematic_backend import KinematicBackend
from schemas import (
    JOINT_COMMAND_KEY,
    JOINT_COMMANDS_KEY,
    JOINT_NAMES,
    JOINT_STATE_KEY,
    ROBOT_STATE_KEY,
    ROBOT_TICKS_KEY,
    ROBOT_TICKS_PER_BLOCK,
    ROBOT_VIEW_KEY,
    TARGET_KEY,
    JointCommand,
    JointState,
    RobotState,
    Target,
    json_schema,
    schema_name,
)
from schemas.rates import robot_view_period_s
from services.common.mcap_log import McapLogWriter, is_complete, read_recording
from services.robot.core import RobotCore
from services.robot.feed import StateFeed
from tests.processes import client_bus, client_flags, running_router, start, stop
from tests.test_bus import PATIENCE_S, Inbox, wait_until
from tests.test_recorder import (
    REPO,
    handshake,
    one_tick,
    railstep,
    recorded,
    robot_state,
    start_recorder,
)
from tests.test_recorder import stop as stop_one
from tests.test_replay import TimedInbox

pytestmark = pytest.mark.timeout(300)
TICK_S = 0.005
TICKS = re.compile(r"after (\d+) ticks")


@pytest.fixture
def router() -> Iterator[str]:
    yield from running_router()


def test_the_robot_feed_puts_every_tick_in_blocks_and_flushes_the_rest(router):
    core = RobotCore(KinematicBackend())
    with client_bus(router) as robot_side, client_bus(router) as listener:
        heard = Inbox()
        listener.subscribe(ROBOT_TICKS_KEY, heard)
        feed = StateFeed(robot_side)
        probe = 0

        def subscribed() -> bool:  # subscriptions propagate: probe blocks until one arrives
            nonlocal probe
            probe += 1
            robot_side.publish(ROBOT_TICKS_KEY, one_tick(robot_state(probe, t=1e6 + probe)))
            time.sleep(0.05)
            return bool(heard.messages())

        assert wait_until(subscribed)
        heard.items.clear()
        outs = [core.tick(None, TICK_S) for _ in range(2 * ROBOT_TICKS_PER_BLOCK + 5)]
        for out in outs:
            feed.tick(out)
        feed.close()
        assert heard.wait_count(3)
    blocks = heard.messages()
    assert [len(block.ticks) for block in blocks] == [10, 10, 5]
    ticks = [tick for block in blocks for tick in block.ticks]
    assert [tick.state for tick in ticks] == [out.robot_state for out in outs]
    assert [tick.joint_state() for tick in ticks] == [out.joint_state for out in outs]
    for block in blocks:  # the oldest tick of a block is the one held longest
        ages = [tick.age_s for tick in block.ticks]
        assert ages == sorted(ages, reverse=True) and block.t == block.ticks[-1].state.t


def bad_blocks() -> dict[str, bytes]:
    """Malformed blocks, each named by what is wrong with it."""
    good = json.loads(one_tick(robot_state(1)).model_dump_json())
    tick = good["ticks"][0]
    spoiled = {
        "wrong lengths": {**good, "ticks": [{**tick, "positions": [0.0] * 11}]},
        "NaN": {**good, "ticks": [{**tick, "velocities": [float("nan")] * 12}]},
        "too many ticks": {**good, "ticks": [tick] * (ROBOT_TICKS_PER_BLOCK + 1)},
    }
    return {what: json.dumps(body).encode() for what, body in spoiled.items()}


def test_the_recorder_refuses_bad_blocks_with_a_clear_error(tmp_path, router):
    log_dir = tmp_path / "logs"
    recorder = start_recorder(log_dir, router, "--no-foxglove")
    with client_bus(router) as bus:
        try:
            path = handshake(bus, log_dir)
            for payload in bad_blocks().values():
                bus.publish_raw(ROBOT_TICKS_KEY, payload)
            good = one_tick(robot_state(2, t=7.0))
            bus.publish(ROBOT_TICKS_KEY, good)
            assert wait_until(lambda: len(recorded(path, ROBOT_STATE_KEY)) == 1)
        finally:
            code = stop_one(recorder)
    stderr = recorder.stderr.read() if recorder.stderr else ""
    assert code == 0, stderr
    # one line for the key (then a count every 10 s), naming the first thing wrong
    assert f"dropped message on {ROBOT_TICKS_KEY}" in stderr, stderr
    assert "malformed RobotTicks" in stderr and "positions" in stderr, stderr
    states = [r.message for r in read_recording(path, keys=[ROBOT_STATE_KEY, JOINT_STATE_KEY])]
    assert states == [good.ticks[0].state, good.ticks[0].joint_state()]


def test_a_walking_robot_pattern_generator_and_recorder_record_every_tick(tmp_path, router):
    """Robot (PyBullet at 5x), pattern generator and navigator walk; the MCAP holds every one
    of the robot's ticks (as many as it says it ran), its joint state, and every command the
    pattern generator sent (seq 0 on, none missing)."""
    log_dir = tmp_path / "logs"
    client = client_flags(router)
    recorder = start("services.recorder", "--log-dir", str(log_dir), "--no-foxglove", *client)
    processes = [recorder]
    try:
        with client_bus(router) as bus:
            assert bus.wait_for_services(["recorder"], PATIENCE_S)
            path = handshake(bus, log_dir)
            robot = start(
                "services.robot",
                "--speed",
                "5",
                # lockstep: each tick waits for the answer to its own state (at the default
                # lag of one tick a pattern generator behind on a loaded machine answers only
                # the newer of two states, and fewer commands than ticks is no fault)
                "--command-lag",
                "0",
                *client,
                stdout=subprocess.PIPE,
                text=True,
            )
            processes += [robot]
            processes += [start("services.pattern_generator", *client)]
            processes += [start("services.navigator", *client)]
            views = Inbox()
            bus.subscribe(ROBOT_VIEW_KEY, views)
            assert bus.wait_for_services(["robot", "pattern-generator", "navigator"], PATIENCE_S)
            target = Target(t=0.0, x=0.15, y=0.0, theta=0.0, source="test")

            def walking() -> bool:
                bus.publish(TARGET_KEY, target)
                return views.wait_for(lambda items: any(m.walking for _, m in items[-40:]))

            assert wait_until(walking, PATIENCE_S)
            walked_from = views.messages()[-1].t  # robot s when it was seen walking
            assert views.wait_for(lambda items: items[-1][1].t > walked_from + 3.0)
            for process in processes[:0:-1]:  # navigator, pattern generator, robot
                process.send_signal(signal.SIGTERM)
            out = robot.communicate(timeout=PATIENCE_S)[0]
            ticks = int(TICKS.search(out).group(1))
            for process in processes[1:]:
                process.wait(timeout=PATIENCE_S)

            def everything_on_disk() -> bool:
                return len(recorded(path, ROBOT_STATE_KEY)) >= ticks

            assert wait_until(everything_on_disk), (len(recorded(path, ROBOT_STATE_KEY)), ticks)
            assert wait_until(lambda: bool(recorded(path, JOINT_COMMAND_KEY)))
    finally:
        stop(processes)
    assert recorder.returncode == 0 and is_complete(path)
    states = [r.message for r in read_recording(path, keys=[ROBOT_STATE_KEY])]
    joints = [r.message for r in read_recording(path, keys=[JOINT_STATE_KEY])]
    commands = [r.message for r in read_recording(path, keys=[JOINT_COMMAND_KEY])]
    stamps = [state.t for state in states]
    assert len(states) == ticks, f"{len(states)} states recorded of the robot's {ticks} ticks"
    assert stamps == pytest.approx([stamps[0] + TICK_S * k for k in range(ticks)], abs=1e-6)
    assert [j.t for j in joints] == stamps  # a joint state per tick, in log-time order too
    assert any(state.walking for state in states) and not any(s.fallen for s in states)
    seqs = [command.seq for command in commands]
    assert seqs == list(range(len(seqs))), "a command missing or out of order"
    assert {command.t for command in commands} <= set(stamps)  # each answers a recorded state
    # From the pattern generator's first answer on the robot waits for each (lockstep); the
    # robot's ticks before it (the pattern generator still starting) go uncommanded.
    answered = [t for t in stamps if t >= commands[0].t]
    assert len(commands) >= 0.9 * len(answered) and len(answered) >= 2.5 / TICK_S
    topics = {record.topic for record in recorded(path)}  # the blocks themselves are not
    assert ROBOT_TICKS_KEY not in topics and JOINT_COMMANDS_KEY not in topics
    # At 5x the view is at 40 Hz of wall time: a state every 25 ticks of robot time (the
    # first gap from the robot's first state, which is always in the view, is shorter).
    view_times = [m.t for m in views.messages()]
    gaps = [round(b - a, 6) for a, b in zip(view_times[1:], view_times[2:], strict=False)]
    assert min(gaps) >= robot_view_period_s(5.0) - 1e-6, gaps
    assert statistics.median(gaps) == pytest.approx(robot_view_period_s(5.0)), gaps


def old_recording(path: Path, count: int = 40) -> list[tuple[str, bytes]]:
    """A recording of the v1 contract, as made before issue 16: joint names in every joint
    message, robot and joint states at 200 Hz. Returns what was written (key, payload)."""
    written: list[tuple[str, bytes]] = []
    writer = McapLogWriter(path)
    try:
        for k in range(count):
            t = 1.0 + TICK_S * k
            state = robot_state(k, t=t)
            messages = [
                (ROBOT_STATE_KEY, json.loads(state.model_dump_json())),
                (
                    JOINT_STATE_KEY,
                    {"t": t, "names": list(JOINT_NAMES), "positions": [0.01 * k] * 12,
                     "velocities": [0.0] * 12},
                ),
                (
                    JOINT_COMMAND_KEY,
                    {"t": t, "names": list(JOINT_NAMES), "positions": [0.02 * k] * 12,
                     "seq": k, "step": 0, "walking": False},
                ),
            ]  # fmt: skip
            for key, body in messages:
                model = {ROBOT_STATE_KEY: RobotState, JOINT_STATE_KEY: JointState}.get(
                    key, JointCommand
                )
                payload = json.dumps(body, separators=(",", ":")).encode()
                time_ns = 1_800_000_000 * 10**9 + k * 5_000_000
                writer.write_json(
                    key,
                    schema_name(model),
                    json_schema(model),
                    payload,
                    log_time_ns=time_ns,
                    publish_time_ns=round(t * 1e9),
                )
                written.append((key, payload))
    finally:
        writer.close()
    return written


def test_an_old_recording_with_names_loads_replays_and_exports(tmp_path, router):
    path = tmp_path / "old.mcap"
    written = old_recording(path)
    assert all(b'"names":["left_hip_yaw"' in r.data for r in recorded(path, JOINT_STATE_KEY))
    loaded = read_recording(path)
    assert len(loaded) == len(written)
    assert all(r.message.names == JOINT_NAMES for r in loaded if r.key != ROBOT_STATE_KEY)

    out = tmp_path / "joints.csv"
    result = railstep("log", "export", str(path), "--topic", JOINT_STATE_KEY, "--csv", str(out))
    assert result.returncode == 0, result.stderr
    with open(out, newline="") as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == 40 and float(rows[3]["positions.left_knee"]) == pytest.approx(0.03)

    inbox = TimedInbox()
    with _replay_bus(router) as replayed:
        replayed.subscribe("railstep/**", inbox)
        process = subprocess.run(
            [sys.executable, "-m", "operator_cli.cli", "replay", str(path), "--rate", "0",
             "--topics", ROBOT_STATE_KEY, JOINT_STATE_KEY, JOINT_COMMAND_KEY,
             *client_flags(router)],
            cwd=REPO, capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL,
        )  # fmt: skip
        assert process.returncode == 0, process.stderr
        assert wait_until(lambda: len(inbox.of(JOINT_COMMAND_KEY)) == 40, 10)
        assert wait_until(lambda: len(inbox.of(JOINT_STATE_KEY)) == 40, 10)
    expected = [r.message for r in loaded if r.key == JOINT_COMMAND_KEY]
    assert [m for _, m in inbox.of(JOINT_COMMAND_KEY)] == expected


def _replay_bus(router: str):
    from tests.test_recorder import open_client_bus

    return open_client_bus(router, prefix="replay")


def test_blocks_nobody_hears_yet_are_held_and_sent_in_order_once_someone_listens(router):
    """A robot started before the recorder: its first blocks wait for a subscriber (up to
    BLOCKS_HELD_UNHEARD), then go out oldest first, so the recording starts at tick 1."""
    core = RobotCore(KinematicBackend())
    with client_bus(router) as robot_side:
        feed = StateFeed(robot_side)
        outs = [core.tick(None, TICK_S) for _ in range(3 * ROBOT_TICKS_PER_BLOCK)]
        for out in outs:
            feed.tick(out)  # nobody listens on the ticks: all held
        with client_bus(router) as listener:
            heard = Inbox()
            listener.subscribe(ROBOT_TICKS_KEY, heard)
            assert wait_until(lambda: robot_side.listened(ROBOT_TICKS_KEY))
            later = [core.tick(None, TICK_S) for _ in range(ROBOT_TICKS_PER_BLOCK)]
            for out in later:
                feed.tick(out)
            assert heard.wait_count(4)
    ticks = [tick for block in heard.messages() for tick in block.ticks]
    assert [tick.state for tick in ticks] == [out.robot_state for out in outs + later]
