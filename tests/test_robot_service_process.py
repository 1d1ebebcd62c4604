"""`python -m services.robot` as a real subprocess, seen from a test-side ZenohBus on loopback.

The test bus is a peer listening on a free loopback port with multicast scouting off; the robot
is a client of it, so no other zenoh on the machine can join.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from robot_sim import kinematics as k
from robot_sim import model
from schemas import (
    JOINT_COMMAND_KEY,
    ROBOT_STATE_KEY,
    ROBOT_TICKS_KEY,
    JointCommand,
    JointState,
    LogRecord,
    RobotState,
    RobotTicks,
    log_key,
)
from schemas.messages import Message
from services.common.bus import ZenohBus
from services.common.zenoh_config import build_zenoh_config
from tests.test_bus import PATIENCE_S, free_tcp_endpoint, wait_until

ROOT = Path(__file__).resolve().parents[1]
HAS_STEP = "step" in JointCommand.model_fields


def com_shift(dy: float) -> tuple[float, ...]:
    """Joint angles standing on the default stance with the COM moved sideways by dy (m)."""
    px, py = model.ROBOT_P_FC
    target = k.TaskSpaceTarget(
        com=(px, dy, model.NOMINAL_COM_HEIGHT),
        pelvis_yaw=0.0,
        left_sole=(px, py, 0.0, 0.0),
        right_sole=(px, -py, 0.0, 0.0),
    )
    return tuple(float(a) for a in k.whole_body_ik(target))


class Robot:
    """A running robot process and what the bus heard from it (latest states, all logs)."""

    def __init__(self, proc: subprocess.Popen, bus: ZenohBus, output: Path) -> None:
        self.proc, self.bus, self.output = proc, bus, output
        self.started = time.monotonic()  # just after Popen: before the robot's time began
        self._changed = threading.Condition()
        self.first: dict[type, Message] = {}
        self.latest: dict[type, Message] = {}
        self.counts: dict[type, int] = {}
        self.logs: list[LogRecord] = []
        for key in (ROBOT_STATE_KEY, ROBOT_TICKS_KEY, log_key("robot")):
            bus.subscribe(key, self._on_message)

    def _on_message(self, key: str, message: Message) -> None:
        if isinstance(message, RobotTicks):  # the joint states travel in the recorder's blocks
            for tick in message.ticks:
                self._on_message(key, tick.joint_state())
        with self._changed:
            kind = type(message)
            self.first.setdefault(kind, message)
            self.latest[kind] = message
            self.counts[kind] = self.counts.get(kind, 0) + 1
            if isinstance(message, LogRecord) and message.service == "robot":
                self.logs.append(message)
            self._changed.notify_all()

    def wait_for(self, predicate: Callable[[], bool], timeout_s: float = PATIENCE_S) -> bool:
        with self._changed:
            return self._changed.wait_for(predicate, timeout_s)

    def logged(self, text: str) -> bool:
        return any(text in record.message for record in self.logs)

    def stop(self, sig: int = signal.SIGTERM) -> tuple[int, float, str]:
        """Signal the process; its exit code, seconds until it exited, and its stdout."""
        start = time.monotonic()
        self.proc.send_signal(sig)
        try:
            self.proc.wait(timeout=PATIENCE_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            return -9, float("inf"), self.output.read_text()
        return self.proc.returncode, time.monotonic() - start, self.output.read_text()


@pytest.fixture
def start_robot(tmp_path: Path) -> Iterator:
    started: list[Robot] = []
    endpoint = free_tcp_endpoint()
    bus = ZenohBus(build_zenoh_config(mode="peer", listen=[endpoint], multicast_scouting=False))

    def start(*extra: str) -> Robot:
        cmd = [
            sys.executable,
            "-m",
            "services.robot",
            "--mode",
            "client",
            "--connect",
            endpoint,
            "--no-multicast-scouting",
            *extra,
        ]
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        env.pop("ZENOH_CONFIG", None)
        # A file, not a pipe: nobody reads while it runs, and a full pipe would block its logging.
        output = tmp_path / f"robot{len(started)}.out"
        with output.open("w") as sink:
            proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=sink, stderr=subprocess.STDOUT)
        robot = Robot(proc, bus, output)
        started.append(robot)
        return robot

    yield start
    for robot in started:
        if robot.proc.poll() is None:
            robot.proc.kill()
            robot.proc.wait()
    bus.close()


# The kinematic backend's process is the same shell (its core is covered by the pure tests):
# behind the slow marker, to keep `make test` inside its time.
@pytest.mark.parametrize("backend", [pytest.param("kinematic", marks=pytest.mark.slow), "pybullet"])
def test_robot_process_publishes_survives_garbage_and_stops_on_sigterm(start_robot, backend):
    robot = start_robot("--speed", "0", "--backend", backend, "--command-timeout", "1000")
    bus = robot.bus
    assert bus.wait_for_services(["robot"], timeout_s=PATIENCE_S)
    assert robot.wait_for(lambda: robot.counts.get(RobotState, 0) > 10)
    assert robot.wait_for(lambda: robot.counts.get(JointState, 0) > 10)
    first, state = robot.first[RobotState], robot.latest[RobotState]
    assert not state.fallen and state.contacts.left and state.contacts.right
    assert state.t > first.t
    assert robot.latest[JointState].names == model.JOINT_NAMES

    # Garbage, then a well-formed command with the joints in the wrong order. Sent again until
    # the LogRecord is heard: periodic streams drop messages under congestion (at --speed 0).
    def send_garbage() -> bool:
        bus.publish_raw(JOINT_COMMAND_KEY, b"\xff\x00 not json")
        bus.publish_raw(JOINT_COMMAND_KEY, b'{"t": 0, "names": [], "positions": [], "seq": 0}')
        return robot.wait_for(
            lambda: robot.logged("dropped message on railstep/joint/command"), 0.5
        )

    swapped = list(model.JOINT_NAMES)
    swapped[0], swapped[6] = swapped[6], swapped[0]

    def send_swapped() -> bool:  # the contract (v2) refuses them: the bus drops the message
        t = robot.latest[RobotState].t
        cmd = {"t": t, "names": swapped, "positions": [0.0] * 12, "seq": 1}
        bus.publish_raw(JOINT_COMMAND_KEY, json.dumps(cmd).encode())
        return robot.wait_for(lambda: robot.logged("must be schemas.JOINT_NAMES"), 0.5)

    t_now = robot.latest[RobotState].t
    assert wait_until(send_garbage)
    assert wait_until(send_swapped)
    assert robot.proc.poll() is None

    # Still running, and executing commands: the joints go to a new posture.
    q = com_shift(0.015)
    fields = {"step": 7, "walking": True} if HAS_STEP else {}

    def reached() -> bool:
        t = robot.latest[RobotState].t
        bus.publish(
            JOINT_COMMAND_KEY,
            JointCommand(t=t, names=model.JOINT_NAMES, positions=q, seq=2, **fields),
        )
        measured = robot.latest[JointState].positions
        return max(abs(a - b) for a, b in zip(measured, q, strict=True)) < 0.02

    assert wait_until(reached)
    if HAS_STEP:
        assert robot.wait_for(lambda: robot.latest[RobotState].step == 7)

    assert robot.latest[RobotState].t > t_now
    code, seconds, out = robot.stop(signal.SIGTERM)
    assert code == 0, out
    assert seconds < 2.0, out
    assert "railstep robot: backend=" in out and "stopped at" in out
    assert bus.wait_for_services_gone(["robot"], timeout_s=PATIENCE_S)


def test_robot_process_stops_on_sigint_and_paces_real_time(start_robot):
    robot = start_robot("--speed", "1", "--backend", "kinematic")
    arrivals: list[tuple[float, float]] = []  # (wall s, robot s)
    robot.bus.subscribe(ROBOT_STATE_KEY, lambda _k, m: arrivals.append((time.monotonic(), m.t)))
    assert robot.bus.wait_for_services(["robot"], timeout_s=PATIENCE_S)
    assert wait_until(lambda: len(arrivals) >= 100)
    code, _, out = robot.stop(signal.SIGINT)
    assert code == 0, out
    # Paced: robot time (s since its reset) never runs ahead of the wall time since the process
    # started, whatever the latency (a message arrives after it was sent) or the load.
    assert arrivals[-1][1] - arrivals[0][1] > 0.3
    assert all(t <= wall - robot.started + 0.01 for wall, t in arrivals)
    assert "speed=1x" in out and "watchdog holds=0" in out


@pytest.mark.parametrize(
    ("display", "expected"),
    [(None, "--gui needs a display"), (":987654", "cannot connect to the X server")],
)
def test_robot_process_refuses_gui_without_display(display, expected):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    if display is not None:
        env["DISPLAY"] = display
    proc = subprocess.run(
        [sys.executable, "-m", "services.robot", "--gui", "--no-multicast-scouting"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2, proc.stderr
    assert expected in proc.stderr


def test_arguments_as_a_railstep_subcommand(monkeypatch) -> None:
    from operator_cli import cli

    monkeypatch.setitem(cli.SUBCOMMANDS, "robot", ("services.robot.service", "the robot"))
    argv = ["robot", "--backend", "kinematic", "--speed", "0", "--initial-stance"]
    argv += ["0.1", "0.2", "0.3", "0.1", "0.1", "0.3", "--connect", "tcp/127.0.0.1:7447"]
    args = cli.build_parser("robot").parse_args(argv)
    assert (args.backend, args.speed, args.gui, args.command_timeout) == (
        "kinematic",
        0,
        False,
        0.1,
    )
    assert args.initial_stance == [0.1, 0.2, 0.3, 0.1, 0.1, 0.3]
    assert args.connect == ["tcp/127.0.0.1:7447"]
    assert args._run.__module__ == "services.robot.service"
    defaults = cli.build_parser("robot").parse_args(["robot"])
    assert (defaults.backend, defaults.speed, defaults.initial_stance) == ("pybullet", 1.0, None)
    for bad in (["--speed", "-1"], ["--speed", "nan"], ["--command-timeout", "0"]):
        with pytest.raises(SystemExit):
            cli.build_parser("robot").parse_args(["robot", *bad])


def test_log_key_is_the_robots() -> None:
    assert log_key("robot") == "railstep/log/robot"


def test_robot_process_waiting_for_its_router_still_stops_on_sigterm() -> None:
    # Nobody listens there: the client's session keeps trying to connect (timeout -1).
    cmd = [sys.executable, "-m", "services.robot", "--backend", "kinematic", "--mode", "client"]
    cmd += ["--connect", free_tcp_endpoint(), "--no-multicast-scouting"]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    env.pop("ZENOH_CONFIG", None)
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, text=True)
    try:
        assert "railstep robot: backend=kinematic" in proc.stdout.readline()
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=PATIENCE_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0
    assert "stopped before the bus opened" in out


def test_run_in_a_thread_until_stop_is_set() -> None:
    import argparse

    from services.robot.service import add_arguments, run

    endpoint = free_tcp_endpoint()
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    args = parser.parse_args(
        ["--backend", "kinematic", "--speed", "0", "--mode", "peer"]
        + ["--listen", endpoint, "--no-multicast-scouting"]
    )
    stop = threading.Event()
    result: list[int] = []
    worker = threading.Thread(target=lambda: result.append(run(args, stop)))
    config = build_zenoh_config(mode="client", connect=[endpoint], multicast_scouting=False)
    worker.start()
    try:
        with ZenohBus(config) as bus:
            assert bus.wait_for_services(["robot"], timeout_s=PATIENCE_S)
            stop.set()
            worker.join(PATIENCE_S)
            assert bus.wait_for_services_gone(["robot"], timeout_s=PATIENCE_S)
    finally:
        stop.set()
        worker.join(PATIENCE_S)
    assert result == [0]
