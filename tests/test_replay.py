"""Replay: the pure player on a fake clock, and `railstep replay` as a real process on zenoh."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh
from hypothesis import given
from hypothesis import strategies as st

from operator_cli.log_tools.replay_core import (
    FASTER,
    PAUSE,
    QUIT,
    SLOWER,
    STEP,
    Done,
    Item,
    Player,
    Send,
    Wait,
    apply_key,
    key_matches,
    parse_keys,
    select,
)
from schemas import HEARTBEAT_KEY, ROBOT_STATE_KEY, ROBOT_VIEW_KEY, Heartbeat
from services.common.mcap_log import McapLogWriter
from services.recorder.core import BODY_TOPIC
from services.recorder.foxglove import robot_body
from services.recorder.foxglove_schemas import SCENE_UPDATE, foxglove_schema
from tests.test_bus import PATIENCE_S, free_tcp_endpoint, wait_until
from tests.test_recorder import REPO, client_flags, open_client_bus, open_test_bus, robot_state

T0 = 1_800_000_000 * 10**9  # ns: log times of the synthetic recordings start here
MS = 1_000_000


def items(times_ms: list[int], topic: str = ROBOT_STATE_KEY) -> list[Item]:
    return [Item(topic, str(index).encode(), T0 + t * MS) for index, t in enumerate(times_ms)]


def run_player(player: Player, start_s: float = 0.0, limit: int = 10_000):
    """Drive ``player`` on a fake clock that jumps to each due time: [(wall s, item)]."""
    now, sent = start_s, []
    for _ in range(limit):
        action = player.poll(now)
        if isinstance(action, Done):
            return sent
        if isinstance(action, Send):
            sent.append((round(now, 9), action.item))
        else:
            assert isinstance(action, Wait) and action.seconds is not None
            now += action.seconds
    return sent


# -- pure core ---------------------------------------------------------------------------------


def test_schedule_follows_log_time_divided_by_rate():
    selection = select(items([0, 100, 250, 1000]))
    for rate in (1.0, 2.0, 0.5):
        sent = run_player(Player(selection, rate=rate, now_s=10.0), start_s=10.0)
        assert [wall for wall, _ in sent] == [10 + t / 1000 / rate for t in (0, 100, 250, 1000)]
    fast = run_player(Player(selection, rate=0, now_s=0.0))
    assert [wall for wall, _ in fast] == [0.0] * 4  # as fast as possible: no wait at all


def test_late_sends_do_not_shift_the_schedule():
    player = Player(select(items([0, 10, 20, 30])), rate=1.0, now_s=0.0)
    assert isinstance(player.poll(0.0), Send)
    assert isinstance(player.poll(0.025), Send) and isinstance(player.poll(0.025), Send)
    wait = player.poll(0.025)
    assert isinstance(wait, Wait) and wait.seconds == pytest.approx(0.005)


def test_window_and_filters():
    recorded = items([0, 100, 200, 300, 400]) + items([50, 150, 350], HEARTBEAT_KEY)
    recorded += [Item(BODY_TOPIC, b"{}", T0)]  # derived Foxglove channel: never replayed
    everything = select(recorded)
    assert len(everything.items) == 8 and everything.duration_s == pytest.approx(0.4)
    window = select(recorded, start_offset_s=0.1, duration_s=0.2)
    assert [(i.topic, i.time_ns - T0) for i in window.items] == [
        (ROBOT_STATE_KEY, 100 * MS),
        (HEARTBEAT_KEY, 150 * MS),
        (ROBOT_STATE_KEY, 200 * MS),
        (ROBOT_STATE_KEY, 300 * MS),
    ]
    assert window.duration_s == pytest.approx(0.2)
    robot = select(recorded, topics=["railstep/robot/**"])
    assert {i.topic for i in robot.items} == {ROBOT_STATE_KEY}
    no_robot = select(recorded, topics=["railstep/**"], exclude=["railstep/*/state"])
    assert {i.topic for i in no_robot.items} == {HEARTBEAT_KEY}
    # The offset counts from the file start: the first heartbeat waits 50 ms after play starts.
    heartbeats = select(recorded, topics=[HEARTBEAT_KEY])
    sent = run_player(Player(heartbeats, rate=1.0, now_s=0.0))
    assert [wall for wall, _ in sent] == [0.05, 0.15, 0.35]


def test_pause_step_and_rate_keys():
    selection = select(items([0, 100, 200, 300, 400]))
    player = Player(selection, rate=1.0, paused=True, now_s=0.0)
    assert player.poll(5.0) == Wait(None)  # paused: nothing, however long
    stepped = apply_key(player, STEP, 5.0)
    assert stepped is not None and stepped.data == b"0"
    assert apply_key(player, STEP, 5.0).data == b"1"
    assert player.progress(5.0).position_s == pytest.approx(0.1)
    apply_key(player, PAUSE, 6.0)  # resume at t=0.1 of the recording
    assert player.poll(6.0) == Wait(pytest.approx(0.1))
    apply_key(player, FASTER, 6.0)
    assert player.rate == 2.0 and player.poll(6.0) == Wait(pytest.approx(0.05))
    assert isinstance(player.poll(6.05), Send)
    apply_key(player, SLOWER, 6.05)
    apply_key(player, SLOWER, 6.05)
    assert player.rate == 0.5 and player.poll(6.05) == Wait(pytest.approx(0.2))
    assert player.step(6.05) is None  # stepping only while paused
    assert parse_keys(b" \x1b[C\x1b[A\x1b[Bq\x1b[Dx") == [PAUSE, STEP, FASTER, SLOWER, QUIT]


def test_loop_restarts_at_the_window_start():
    player = Player(select(items([0, 100])), rate=1.0, loop=True, now_s=0.0)
    sent = run_player(player, limit=11)
    walls = [wall for wall, _ in sent]
    assert walls[:6] == [0.0, 0.1, 0.1, 0.2, 0.2, 0.3] and player.loops >= 2
    assert player.progress(0.3).duration_s == pytest.approx(0.1)


chunk = st.sampled_from(["railstep", "robot", "state", "log", "a", "*", "**"])


@given(
    st.lists(chunk, min_size=1, max_size=5),
    st.lists(chunk.filter(lambda c: "*" not in c), min_size=1, max_size=5),
)
def test_key_matching_agrees_with_zenoh(pattern, key):
    expr, concrete = "/".join(pattern), "/".join(key)
    canonical = zenoh.KeyExpr.autocanonize(expr)  # zenoh refuses '**/*', means '*/**'
    assert key_matches(expr, concrete) == canonical.includes(zenoh.KeyExpr(concrete))


# -- the process -------------------------------------------------------------------------------


class TimedInbox:
    def __init__(self) -> None:
        self.items: list[tuple[float, str, object]] = []
        self.lock = threading.Lock()

    def __call__(self, key, message) -> None:
        with self.lock:
            self.items.append((time.monotonic(), key, message))

    def of(self, key: str) -> list[tuple[float, object]]:
        with self.lock:
            return [(t, m) for t, k, m in self.items if k == key]

    def clear(self) -> None:
        with self.lock:
            self.items.clear()


def write_recording(path: Path, seconds: float = 1.0) -> Path:
    """Robot states at 100 Hz and heartbeats at 10 Hz over ``seconds``, plus a Foxglove body."""
    with McapLogWriter(path) as writer:
        writer.write_json(
            BODY_TOPIC,
            SCENE_UPDATE,
            foxglove_schema(SCENE_UPDATE),
            b'{"deletions":[],"entities":[]}',
            log_time_ns=T0,
            publish_time_ns=T0,
        )
        for step in range(round(seconds * 100) + 1):
            log_time = T0 + step * 10 * MS
            writer.write(ROBOT_STATE_KEY, robot_state(step), log_time_ns=log_time)
            if step % 10 == 0:
                beat = Heartbeat(t=step * 0.01, source="recorded", seq=step // 10)
                writer.write(HEARTBEAT_KEY, beat, log_time_ns=log_time + 1)
    assert robot_body(0)  # the real body builds too (the file holds an empty one)
    return path


def replay(path: Path, endpoint: str, *args: str, wait: bool = True):
    command = [sys.executable, "-m", "operator_cli.cli", "replay", str(path), *args]
    process = subprocess.Popen(
        command + client_flags(endpoint),
        cwd=REPO,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    if not wait:
        return process
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 0, stderr
    return stderr


@pytest.fixture
def buses():
    """(live, replayed): a peer without prefix and a client of it under 'replay'."""
    endpoint = free_tcp_endpoint()
    live = open_test_bus(endpoint)
    replayed = open_client_bus(endpoint, prefix="replay")
    live_inbox, replay_inbox = TimedInbox(), TimedInbox()
    live.subscribe("railstep/**", live_inbox)
    replayed.subscribe("railstep/**", replay_inbox)
    yield endpoint, live_inbox, replay_inbox
    replayed.close()
    live.close()


def test_rate_two_halves_the_wall_time_under_the_prefix_only(tmp_path, buses):
    endpoint, live_inbox, replay_inbox = buses
    path = write_recording(tmp_path / "run.mcap", seconds=1.0)
    spans = {}
    for rate in ("1", "2"):
        replay_inbox.clear()
        stderr = replay(path, endpoint, "--rate", rate)
        assert wait_until(lambda: len(replay_inbox.of(ROBOT_STATE_KEY)) >= 101, 5), stderr
        states = replay_inbox.of(ROBOT_STATE_KEY)
        assert [m.step for _, m in states] == [robot_state(s).step for s in range(101)]
        assert [m.t for _, m in states] == [robot_state(s).t for s in range(101)]
        assert len(replay_inbox.of(HEARTBEAT_KEY)) == 11
        spans[rate] = states[-1][0] - states[0][0]
        assert "replayed 153 messages" in stderr and "1 derived foxglove" in stderr
        # a recording without the robot view gets it derived (101 states 10 ms apart: 41)
        assert "41 robot views derived" in stderr
        assert len(replay_inbox.of(ROBOT_VIEW_KEY)) == 41
    ratio = spans["2"] / spans["1"]
    print(f"replay wall spans: rate 1 {spans['1']:.3f} s, rate 2 {spans['2']:.3f} s, "
          f"ratio {ratio:.3f}")  # fmt: skip
    assert spans["1"] == pytest.approx(1.0, rel=0.1)
    assert ratio == pytest.approx(0.5, rel=0.1)
    assert live_inbox.items == []  # nothing reached the live root


def test_topic_filter_offset_and_duration(tmp_path, buses):
    endpoint, _, replay_inbox = buses
    path = write_recording(tmp_path / "run.mcap", seconds=1.0)
    replay(path, endpoint, "--rate", "0", "--topics", "railstep/robot/**",
           "--start-offset", "0.5", "--duration", "0.2", "--quiet")  # fmt: skip
    assert wait_until(lambda: len(replay_inbox.of(ROBOT_STATE_KEY)) >= 21, 5)
    time.sleep(0.2)  # anything else in flight would arrive meanwhile
    assert [round(m.t * 100) for _, m in replay_inbox.of(ROBOT_STATE_KEY)] == list(range(50, 71))
    assert replay_inbox.of(HEARTBEAT_KEY) == []
    replay_inbox.clear()
    replay(path, endpoint, "--rate", "0", "--exclude", "railstep/robot/**", "--quiet")
    assert wait_until(lambda: len(replay_inbox.of(HEARTBEAT_KEY)) >= 11, 5)
    time.sleep(0.2)
    assert replay_inbox.of(ROBOT_STATE_KEY) == []


def test_as_fast_as_possible_delivers_every_message_in_order(tmp_path):
    """--rate 0 blocks on a congested link instead of dropping: every one of 30,000 robot
    states reaches a subscriber on another session, in order, through a router."""
    from services.common.bus import ZenohBus
    from services.common.zenoh_config import build_zenoh_config, start_router

    count = 30_000
    path = tmp_path / "burst.mcap"
    with McapLogWriter(path) as writer:
        for step in range(count):
            writer.write(ROBOT_STATE_KEY, robot_state(step), log_time_ns=T0 + step * MS)
    endpoint = free_tcp_endpoint()
    inbox = TimedInbox()
    with start_router(endpoint):
        config = build_zenoh_config(mode="client", connect=[endpoint], multicast_scouting=False)
        with ZenohBus(config, prefix="replay") as replayed:
            replayed.subscribe(ROBOT_STATE_KEY, inbox)
            stderr = replay(path, endpoint, "--rate", "0", "--quiet")
            delivered = wait_until(lambda: len(inbox.of(ROBOT_STATE_KEY)) >= count, 30)
            got = [round(m.t * 100) for _, m in inbox.of(ROBOT_STATE_KEY)]
            missing = sorted(set(range(count)) - set(got))
            assert delivered, (
                f"{len(got)} of {count} delivered, missing {missing[:3]}..{missing[-3:]}; {stderr}"
            )
    steps = [round(m.t * 100) for _, m in inbox.of(ROBOT_STATE_KEY)]  # robot_state(s).t = s/100
    assert steps == list(range(count))
    assert "replayed " in stderr and "messages in" in stderr  # states plus derived views
    assert "the last came back through the router" in stderr


def test_loop_until_sigterm_then_exits_cleanly(tmp_path, buses):
    endpoint, _, replay_inbox = buses
    path = write_recording(tmp_path / "run.mcap", seconds=0.2)
    process = replay(path, endpoint, "--loop", "--rate", "2", "--topics", HEARTBEAT_KEY,
                     wait=False)  # fmt: skip
    try:
        assert wait_until(lambda: len(replay_inbox.of(HEARTBEAT_KEY)) >= 9, PATIENCE_S)
    finally:
        process.send_signal(signal.SIGTERM)
        _, stderr = process.communicate(timeout=PATIENCE_S)
    assert process.returncode == 0, stderr
    seqs = [m.seq for _, m in replay_inbox.of(HEARTBEAT_KEY)]
    assert seqs[:9] == [0, 1, 2] * 3  # three heartbeats per loop, again and again
    assert "SIGTERM" in stderr and "Traceback" not in stderr


def test_bad_input_exits_2_with_one_line(tmp_path):
    not_mcap = tmp_path / "notes.mcap"
    not_mcap.write_text("hello")
    recording = write_recording(tmp_path / "run.mcap", seconds=0.1)
    for args in (
        [str(tmp_path / "missing.mcap")],
        [str(not_mcap)],
        [str(recording), "--topics", "railstep/nothing/**"],
        [str(recording), "--start-offset", "5"],
        [str(recording), "--prefix", "bad prefix"],
        [str(recording), "--rate", "-1"],
    ):
        result = subprocess.run(
            [sys.executable, "-m", "operator_cli.cli", "replay", *args],
            cwd=REPO, capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        assert result.returncode == 2, (args, result.stderr)
        assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr, args


def test_keys_on_a_terminal_pause_step_and_resume(tmp_path, buses):
    """stdin a real pseudo-terminal: start paused, right arrow sends one message, space plays."""
    import os
    import pty

    endpoint, _, replay_inbox = buses
    path = write_recording(tmp_path / "run.mcap", seconds=0.2)
    master, slave = pty.openpty()
    process = subprocess.Popen(
        [sys.executable, "-m", "operator_cli.cli", "replay", str(path), "--start-paused",
         "--topics", ROBOT_STATE_KEY, "--rate", "4", *client_flags(endpoint)],
        cwd=REPO, stdin=slave, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    os.close(slave)
    try:
        assert not wait_until(lambda: replay_inbox.of(ROBOT_STATE_KEY), 1.0)  # paused
        os.write(master, b"\x1b[C")  # right arrow: one message
        assert wait_until(lambda: len(replay_inbox.of(ROBOT_STATE_KEY)) >= 1)
        os.write(master, b"\x1b[C")
        assert wait_until(lambda: len(replay_inbox.of(ROBOT_STATE_KEY)) >= 2)
        time.sleep(0.3)
        assert [round(m.t * 100) for _, m in replay_inbox.of(ROBOT_STATE_KEY)] == [0, 1]
        os.write(master, b" ")  # resume: the rest follows
        assert wait_until(lambda: len(replay_inbox.of(ROBOT_STATE_KEY)) >= 21)
        _, stderr = process.communicate(timeout=PATIENCE_S)
    finally:
        if process.poll() is None:
            process.kill()
        os.close(master)
    assert process.returncode == 0, stderr
    assert [round(m.t * 100) for _, m in replay_inbox.of(ROBOT_STATE_KEY)] == list(range(21))
