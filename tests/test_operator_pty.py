"""`python -m operator_cli.keyboard` in a real pseudo-terminal, talking zenoh over loopback.

The test side is a zenoh peer listening on a free loopback port, scouting off; the operator
is a client of it. Keys go in through the pty's master side, the screen comes out of it.
"""

import math
import os
import signal
import subprocess
import sys
import termios
import threading
import time
from collections.abc import Callable, Iterator

import pytest

from operator_cli.keyboard.terminal import ALT_SCREEN_OFF, ALT_SCREEN_ON, CURSOR_SHOW
from schemas import (
    HEARTBEAT_KEY,
    ROBOT_VIEW_KEY,
    STEER_KEY,
    STOP_KEY,
    TARGET_KEY,
    Heartbeat,
    LogRecord,
    RobotState,
    Steer,
    StopCommand,
    Target,
    log_key,
)
from schemas.messages import Message
from services.common.bus import ZenohBus
from services.common.zenoh_config import build_zenoh_config
from tests.messages import standing_state
from tests.pty_operator import KeyRepeater, PtyOperator
from tests.test_bus import free_tcp_endpoint
from tests.waiting import PATIENCE_S


class Inbox:
    """Messages of one key, collected from zenoh's threads."""

    def __init__(self) -> None:
        self.items: list[Message] = []
        self._changed = threading.Condition()

    def __call__(self, _key: str, message: Message) -> None:
        with self._changed:
            self.items.append(message)
            self._changed.notify_all()

    def wait_for(self, predicate: Callable[[list[Message]], bool]) -> list[Message]:
        with self._changed:
            assert self._changed.wait_for(lambda: predicate(self.items), PATIENCE_S), self.items
            return list(self.items)

    def snapshot(self) -> list[Message]:
        with self._changed:
            return list(self.items)


@pytest.fixture
def zenoh_side() -> Iterator[tuple[ZenohBus, str]]:
    endpoint = free_tcp_endpoint()
    config = build_zenoh_config(mode="peer", listen=[endpoint], multicast_scouting=False)
    with ZenohBus(config) as bus:
        yield bus, endpoint


@pytest.fixture
def start_operator(zenoh_side) -> Iterator[Callable[..., PtyOperator]]:
    bus, endpoint = zenoh_side
    started: list[PtyOperator] = []

    def start(*extra: str, stderr: int | None = None) -> PtyOperator:
        operator = PtyOperator(endpoint, *extra, stderr=stderr)
        started.append(operator)
        assert bus.wait_for_services(["operator"], PATIENCE_S), operator.output
        return operator

    yield start
    for operator in started:
        operator.close()


def robot_state(x: float, y: float, yaw: float) -> RobotState:
    return standing_state(x, y, yaw, half_width=0.0, cop=(x, y), step=3, walking=True)


def publish_until_seen(
    bus: ZenohBus, operator: PtyOperator, message: Message, text: str, key: str = ROBOT_VIEW_KEY
) -> None:
    """Publish ``message`` until the screen shows ``text``: subscriptions propagate lazily."""
    deadline = time.monotonic() + PATIENCE_S
    since = operator.mark()
    while not operator.seen(text, since):
        assert time.monotonic() < deadline, f"{text!r} never shown:\n{operator.output[-3000:]}"
        bus.publish(key, message)
        time.sleep(0.02)


def terminal_is_restored(operator: PtyOperator) -> None:
    assert termios.tcgetattr(operator.slave) == operator.sane
    tail = operator.output
    assert tail.rfind(CURSOR_SHOW) > tail.rfind(ALT_SCREEN_ON)
    assert tail.rfind(ALT_SCREEN_OFF) > tail.rfind(ALT_SCREEN_ON)


def poses(targets: list[Message]) -> list[tuple[float, float, float]]:
    return [(m.x, m.y, m.theta) for m in targets if isinstance(m, Target)]


def test_nudge_keys_in_a_pty_publish_targets_stop_and_heartbeats_then_q_exits_cleanly(
    zenoh_side, start_operator
):
    bus, _ = zenoh_side
    targets, stops, beats = Inbox(), Inbox(), Inbox()
    bus.subscribe(TARGET_KEY, targets)
    bus.subscribe(STOP_KEY, stops)
    bus.subscribe(HEARTBEAT_KEY, beats)
    navigator = bus.declare_liveliness("navigator")  # some other service, shown as alive

    operator = start_operator("--nudge")
    yaw = math.pi / 2
    publish_until_seen(bus, operator, robot_state(1.0, 2.0, yaw), "x=+1.000 m  y=+2.000 m")
    operator.wait_for_text("services   navigator, operator")
    operator.wait_for_text("mode       walking")
    attributes = termios.tcgetattr(operator.slave)
    assert not attributes[3] & (termios.ECHO | termios.ICANON)  # keyboard mode is on

    expected: list[tuple[float, float, float]] = []

    def press(keys: bytes, pose: tuple[float, float, float], screen: str) -> None:
        since = operator.mark()
        operator.send(keys)
        expected.append(pose)
        got = poses(targets.wait_for(lambda items: len(items) >= len(expected)))
        assert len(got) == len(expected)
        for pose_got, pose_expected in zip(got, expected, strict=True):
            assert pose_got == pytest.approx(pose_expected, abs=1e-9)
        operator.wait_for_text("target     " + screen, since)

    # Facing world +y: forward is +y, a left turn adds 0.2 rad, the arrow goes forward again.
    press(b"i", (1.0, 2.1, yaw), "x=+1.000 m  y=+2.100 m  theta=+1.571 rad")
    press(b"u", (1.0, 2.1, yaw + 0.2), "x=+1.000 m  y=+2.100 m  theta=+1.771 rad")
    heading = yaw + 0.2
    press(
        b"\x1b[A",
        (1.0 + 0.1 * math.cos(heading), 2.1 + 0.1 * math.sin(heading), heading),
        "x=+0.980 m  y=+2.198 m  theta=+1.771 rad",
    )
    assert all(m.source == "operator" and m.frame == "world" for m in targets.snapshot())

    refused = LogRecord(t=1.0, level="warning", service="navigator", message="target refused")
    publish_until_seen(
        bus, operator, refused, "last       navigator warning: target refused", log_key("navigator")
    )

    since = operator.mark()
    operator.send(b"+")
    operator.wait_for_text("step size  0.15 m / 0.3 rad", since)

    operator.send(b" ")
    (stop,) = stops.wait_for(lambda items: len(items) >= 1)
    assert isinstance(stop, StopCommand)
    assert (stop.source, stop.reason) == ("operator", "operator stop key")

    # Heartbeats while it runs: from the operator, seq counting up by one.
    got = beats.wait_for(lambda items: len(items) >= 5)
    assert all(isinstance(b, Heartbeat) and b.source == "operator" for b in got)
    seqs = [b.seq for b in got if isinstance(b, Heartbeat)]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))

    operator.send(b"q")
    assert operator.wait() == 0
    assert [m.reason for m in stops.wait_for(lambda items: len(items) >= 2)] == [
        "operator stop key",
        "operator quit",
    ]
    assert len(targets.snapshot()) == 3  # '+' and space sent no target
    terminal_is_restored(operator)
    assert bus.wait_for_services_gone(["operator"], PATIENCE_S)
    navigator.close()


@pytest.mark.parametrize(("signum", "status"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_stops_the_robot_and_restores_the_terminal(
    zenoh_side, start_operator, signum, status
):
    bus, _ = zenoh_side
    stops = Inbox()
    bus.subscribe(STOP_KEY, stops)
    operator = start_operator()
    operator.wait_for_text("services   operator")
    operator.process.send_signal(signum)
    assert operator.wait() == status
    (stop,) = stops.wait_for(lambda items: len(items) >= 1)
    assert isinstance(stop, StopCommand) and stop.reason == "operator quit"
    terminal_is_restored(operator)
    assert f"quit on {signal.Signals(signum).name}" in operator.output


def sticks(items: list[Message]) -> list[tuple[float, float, float]]:
    return [(m.x, m.y, m.yaw) for m in items if isinstance(m, Steer)]


def test_a_held_key_streams_steers_and_its_release_a_centred_one(zenoh_side, start_operator):
    bus, _ = zenoh_side
    steer, stops = Inbox(), Inbox()
    bus.subscribe(STEER_KEY, steer)
    bus.subscribe(STOP_KEY, stops)
    operator = start_operator("--speed", "0.6")
    operator.wait_for_text("hold to walk")
    operator.wait_for_text("services   operator")

    held = KeyRepeater(operator, b"i")
    # Many repeats arrive and keep the robot walking: forward at the speed, nothing else.
    got = steer.wait_for(lambda items: len(items) >= 5)
    held.release()
    got = steer.wait_for(lambda items: items[-1].centred)
    assert got[-1].centred
    assert set(sticks(got[:-1])) == {(0.6, 0.0, 0.0)}
    assert all(m.source == "operator" for m in got)
    assert stops.snapshot() == []  # a release is a centred stick, not a StopCommand

    # Shift-J steps sideways (left, +y); k stops with a StopCommand at once.
    since = len(steer.snapshot())
    held = KeyRepeater(operator, b"J")
    steer.wait_for(lambda items: len(items) >= since + 2)
    held.release()
    operator.send(b"k")
    (stop,) = stops.wait_for(lambda items: len(items) >= 1)
    assert (stop.source, stop.reason) == ("operator", "operator stop key")
    assert (0.0, 0.6, 0.0) in sticks(steer.snapshot()[since:])

    operator.send(b"x")  # any unbound key stops too
    stops.wait_for(lambda items: len(items) >= 2)
    assert stops.snapshot()[-1].reason == "operator key 'x'"
    operator.send(b"q")
    assert operator.wait() == 0
    terminal_is_restored(operator)


def test_sighup_stops_the_robot_and_exits_0_with_the_terminal_restored(zenoh_side, start_operator):
    bus, _ = zenoh_side
    steer, stops = Inbox(), Inbox()
    bus.subscribe(STEER_KEY, steer)
    bus.subscribe(STOP_KEY, stops)
    operator = start_operator()
    operator.wait_for_text("services   operator")
    held = KeyRepeater(operator, b"u")
    steer.wait_for(lambda items: len(items) >= 2)
    operator.process.send_signal(signal.SIGHUP)  # what the kernel sends on a hang-up
    assert operator.wait() == 0
    held.release()
    (stop,) = stops.wait_for(lambda items: len(items) >= 1)
    assert (stop.source, stop.reason) == ("operator", "operator terminal hung up")
    terminal_is_restored(operator)
    assert "terminal hung up" in operator.output
    assert "Traceback" not in operator.output


def test_closing_the_terminal_stops_the_robot_and_exits_0_without_a_traceback(
    zenoh_side, start_operator, tmp_path
):
    bus, _ = zenoh_side
    stops = Inbox()
    bus.subscribe(STOP_KEY, stops)
    with open(tmp_path / "stderr", "w+b") as stderr:
        operator = start_operator(stderr=stderr.fileno())
        operator.wait_for_text("services   operator")
        operator.hang_up()  # reads give EOF/EIO, writes EIO, tcsetattr EIO
        assert operator.wait() == 0
        (stop,) = stops.wait_for(lambda items: len(items) >= 1)
        assert (stop.source, stop.reason) == ("operator", "operator terminal hung up")
        stderr.seek(0)
        errors = stderr.read().decode()
    assert "Traceback" not in errors and "termios.error" not in errors, errors


def test_heartbeats_stop_when_the_process_is_killed(zenoh_side, start_operator):
    bus, _ = zenoh_side
    beats = Inbox()
    bus.subscribe(HEARTBEAT_KEY, beats)
    operator = start_operator()
    beats.wait_for(lambda items: len(items) >= 3)
    operator.process.kill()
    operator.process.wait()
    # The token vanishes when zenoh sees the connection close: every beat sent before that
    # has been delivered by then. None may follow in many heartbeat periods.
    assert bus.wait_for_services_gone(["operator"], PATIENCE_S)
    count = len(beats.snapshot())
    time.sleep(1.0)  # 10 heartbeat periods
    assert len(beats.snapshot()) == count


def test_without_a_terminal_it_says_so_and_exits_2():
    result = subprocess.run(
        [sys.executable, "-m", "operator_cli.keyboard", "--no-multicast-scouting"],
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=PATIENCE_S,
    )
    assert result.returncode == 2
    assert "stdin is not a terminal" in result.stderr


def test_ctrl_c_is_a_key_that_quits_like_q(zenoh_side, start_operator):
    bus, _ = zenoh_side
    stops = Inbox()
    bus.subscribe(STOP_KEY, stops)
    operator = start_operator()
    operator.wait_for_text("services   operator")
    operator.send(b"\x03")  # keyboard mode: no SIGINT from the terminal, a byte instead
    assert operator.wait() == 0
    (stop,) = stops.wait_for(lambda items: len(items) >= 1)
    assert isinstance(stop, StopCommand) and stop.reason == "operator quit"
    terminal_is_restored(operator)


def test_the_command_module_fits_the_railstep_cli(monkeypatch, capsys):
    from operator_cli import cli

    monkeypatch.setitem(
        cli.SUBCOMMANDS, "operator", ("operator_cli.keyboard.command", "keyboard operator")
    )
    with open(os.devnull) as devnull:
        monkeypatch.setattr(sys, "stdin", devnull)
        assert cli.main(["operator", "--step-level", "3", "--no-multicast-scouting"]) == 2
    assert "stdin is not a terminal" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["operator", "--step-level", "11"])  # beyond the bounds
