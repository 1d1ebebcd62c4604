"""The hot path of issue 16, old code path against new in one run: `railstep up --speed 5`
(recorder included) walking on the soak's kind of target stream (a random world target in a
0.8 m disc every 2-6 s of robot time, so it is walking nearly all the time), once from the
baseline commit (checked out into a temporary git worktree, run with its own code) and once
from this tree.

Printed for each: the multiple of real time (200 ticks/s = 1x), CPU per 5 ms tick summed over
every stack process (from /proc: `railstep up` and all it started), the share of the robot's
commanded ticks that executed a command answering a state at most one tick old (the robot's
own count; the baseline does not count it), the share of the robot's ticks whose state the
MCAP holds, the share of those states walking (a step in progress), and each process's share
of one core while walking (what the CPU per tick is made of). The machine's load average goes
with the figures: compare the ratios.

RAILSTEP_HOT_PATH_BASELINE (a commit, default 5d375ae), RAILSTEP_HOT_PATH_SECONDS (default 20)
and RAILSTEP_HOT_PATH_SPEED (default 5; 1 for the real-time figures) choose the run.
"""

from __future__ import annotations

import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from mcap.reader import make_reader

from bench.bench_sim_speed import TICKS_PER_S, cpu_seconds_by_service, robot_rate
from bench.bench_stack import free_port, post, wait_healthy
from bench.proc_stats import cpu_seconds
from tests.test_soak import random_target  # the soak's own target stream

# The last commit before the hot-path redesign (issue 16): the "old path".
BASELINE = os.environ.get("RAILSTEP_HOT_PATH_BASELINE", "5d375ae")
SECONDS = float(os.environ.get("RAILSTEP_HOT_PATH_SECONDS", "20"))
SPEED = float(os.environ.get("RAILSTEP_HOT_PATH_SPEED", "5"))
REPO = Path(__file__).resolve().parent.parent
FRESH = re.compile(r"fresh commands (\d+)/(\d+) ticks")
TICKS = re.compile(r"after (\d+) ticks")


@dataclass(frozen=True)
class StackFigures:
    """One whole-stack run: x real time, CPU per tick (s), fresh and recorded shares, each
    process's share of one core (fraction) while walking."""

    speed: float
    cpu_per_tick_s: float
    fresh_share: float | None
    recorded_share: float
    walking_share: float  # of the recorded states: a step in progress (0 if not recorded)
    load: float
    core_share: dict[str, float]


def recorded_states(log_dir: Path) -> tuple[int, int]:
    """RobotStates in every MCAP file under `log_dir` (distinct robot times), and how many of
    them have a step in progress."""
    walking: dict[float, bool] = {}
    for path in log_dir.rglob("*.mcap"):
        with path.open("rb") as stream:
            for _schema, _channel, message in make_reader(stream).iter_messages(
                topics=["railstep/robot/state"]
            ):
                state = json.loads(message.data)
                walking[state["t"]] = bool(state.get("walking", False))
    return len(walking), sum(walking.values())


def run_stack(code: Path, seconds: float = SECONDS, speed: float = SPEED) -> StackFigures:
    """`railstep up --speed` from the tree `code`, walking for `seconds` of wall time."""
    router, port = f"tcp/127.0.0.1:{free_port()}", free_port()
    log_dir = Path(tempfile.mkdtemp(prefix="railstep-hot-path-"))
    env = {**os.environ, "PYTHONPATH": str(code)}
    up = subprocess.Popen(
        [sys.executable, "-m", "operator_cli.cli", "up", "--speed", str(speed), "--port",
         str(port), "--router", router, "--log-dir", str(log_dir)],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, cwd=code, env=env,
    )  # fmt: skip
    url = f"http://127.0.0.1:{port}"
    try:
        wait_healthy(url)
        before = {**cpu_seconds_by_service(up.pid), "up": cpu_seconds(up.pid)}
        started = time.monotonic()
        rng = random.Random(20261213)  # the soak's seed: the same targets for both trees
        while time.monotonic() - started < seconds:
            post(url + "/target", random_target(rng))
            time.sleep(rng.uniform(2.0, 6.0) / speed)  # 2-6 s of robot time at full pace
        after = {**cpu_seconds_by_service(up.pid), "up": cpu_seconds(up.pid)}
        wall, load = time.monotonic() - started, os.getloadavg()[0]
    finally:
        up.send_signal(signal.SIGINT)
        out = up.communicate(timeout=60)[0]
    try:
        rate = robot_rate(out)
        fresh = FRESH.search(out)
        ticks = int(TICKS.search(out).group(1))
        recorded, walking = recorded_states(log_dir)
    finally:
        shutil.rmtree(log_dir, ignore_errors=True)
    # CPU s each process used while walking (one restarted meanwhile: all of its time)
    used = {name: after[name] - before.get(name, 0.0) for name in after}
    return StackFigures(
        speed=rate / TICKS_PER_S,
        cpu_per_tick_s=sum(used.values()) / wall / rate,
        fresh_share=None if fresh is None else int(fresh[1]) / max(1, int(fresh[2])),
        recorded_share=recorded / max(1, ticks),
        walking_share=walking / max(1, recorded),
        load=load,
        core_share={name: seconds_used / wall for name, seconds_used in used.items()},
    )


def recorder_cpu_per_tick(ticks: int = 2000) -> tuple[float, float]:
    """The recorder's own work per tick (CPU s, decoding and writing, Foxglove channels on),
    in this process on a real MCAP file, received as at SPEED x real time: (the per-tick
    messages of the old path, v1 joint messages with names; the blocks of this tree)."""
    from robot_sim.kinematics import standing_joint_angles
    from schemas import (
        JOINT_COMMAND_KEY,
        JOINT_COMMANDS_KEY,
        JOINT_NAMES,
        JOINT_STATE_KEY,
        ROBOT_STATE_KEY,
        ROBOT_TICKS_KEY,
        ROBOT_TICKS_PER_BLOCK,
        CommandTick,
        Contacts,
        JointCommand,
        JointCommands,
        RobotState,
        RobotTick,
        RobotTicks,
        decode,
        encode,
    )
    from services.common.mcap_log import McapLogWriter
    from services.recorder.core import Recorder

    q = tuple(float(a) for a in standing_joint_angles())
    states = [
        RobotState(
            t=0.005 * k,
            base=(0.001 * k, 0.0, 0.23, 0.0, 0.0, 0.0),
            left_foot=(0.001 * k, 0.044, 0.0, 0.0),
            right_foot=(0.001 * k, -0.044, 0.0, 0.0),
            contacts=Contacts(left=True, right=True),
            cop=(0.001 * k, 0.0),
            fallen=False,
            step=k // 100,
            walking=True,
        )
        for k in range(ticks)
    ]
    names = list(JOINT_NAMES)
    old: list[tuple[str, bytes, float]] = []  # (key, payload, received at: robot s at 1x)
    for k, state in enumerate(states):
        joints = {"t": state.t, "names": names, "positions": q, "velocities": [0.0] * 12}
        command = {"t": state.t, "names": names, "positions": q, "seq": k, "step": 0}
        old += [(ROBOT_STATE_KEY, encode(state), state.t)]
        old += [(JOINT_STATE_KEY, json.dumps(joints).encode(), state.t)]
        old += [(JOINT_COMMAND_KEY, json.dumps(command).encode(), state.t)]
    new: list[tuple[str, bytes, float]] = []
    for start in range(0, ticks, ROBOT_TICKS_PER_BLOCK):
        chunk = states[start : start + ROBOT_TICKS_PER_BLOCK]
        last = chunk[-1].t
        ages = [round(last - s.t, 6) for s in chunk]
        robot = [
            RobotTick(state=s, positions=q, velocities=(0.0,) * 12, age_s=age)
            for s, age in zip(chunk, ages, strict=True)
        ]
        sent = [
            CommandTick(command=JointCommand(t=s.t, positions=q, seq=start + i), age_s=age)
            for i, (s, age) in enumerate(zip(chunk, ages, strict=True))
        ]
        new += [(ROBOT_TICKS_KEY, encode(RobotTicks(t=last, ticks=tuple(robot))), last)]
        new += [(JOINT_COMMANDS_KEY, encode(JointCommands(t=last, ticks=tuple(sent))), last)]

    def cost(payloads: list[tuple[str, bytes, float]]) -> float:
        with tempfile.TemporaryDirectory() as log_dir:
            epoch = 1_800_000_000 * 10**9
            recorder = Recorder(Path(log_dir), McapLogWriter, clock_ns=lambda: epoch)
            # received as at SPEED x real time: the Foxglove channels are rate-limited on wall time
            started = time.process_time()
            for key, payload, received in payloads:
                at = epoch + round(received / SPEED * 1e9)
                recorder.record(key, decode(key, payload), at, payload)  # as its Inbox hands it
            recorder.close()
            return (time.process_time() - started) / ticks

    return cost(old), cost(new)


def baseline_tree(into: Path) -> Path:
    """The baseline commit checked out (detached) at `into`."""
    subprocess.run(
        ["git", "-C", str(REPO), "worktree", "add", "--detach", str(into), BASELINE],
        check=True, capture_output=True,
    )  # fmt: skip
    return into


def shares(name: str, figures: StackFigures) -> str:
    """Each process's share of one core (%) and its CPU per tick (ms), largest first."""
    parts = sorted(figures.core_share.items(), key=lambda item: -item[1])
    ticks_per_s = figures.speed * TICKS_PER_S
    return f"  {name:9s} " + ", ".join(
        f"{proc} {100 * share:.0f}% ({1e3 * share / ticks_per_s:.2f} ms)" for proc, share in parts
    )


def line(name: str, figures: StackFigures) -> str:
    """One row of the side-by-side table."""
    fresh = "   n/a" if figures.fresh_share is None else f"{100 * figures.fresh_share:5.1f}%"
    return (
        f"  {name:9s} {figures.speed:5.2f}x   {figures.cpu_per_tick_s * 1e3:5.2f} ms   {fresh}"
        f"   {100 * figures.recorded_share:6.2f}%   {100 * figures.walking_share:5.1f}%"
        f"   load {figures.load:.1f}"
    )


def main() -> None:
    """The old path and this tree, one after the other in one run, then the ratios."""
    into = Path(tempfile.mkdtemp(prefix="railstep-baseline-")) / "tree"
    try:
        old_tree = baseline_tree(into)
    except (OSError, subprocess.CalledProcessError) as error:
        print(f"no baseline tree ({error}): the new path alone")
        old_tree = None
    try:
        old = None if old_tree is None else run_stack(old_tree)
        new = run_stack(REPO)
    finally:
        if old_tree is not None:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(into)],
                           capture_output=True)  # fmt: skip
    print(f"railstep up --speed {SPEED:g}, walking {SECONDS:g} s (old = {BASELINE}):")
    print("  path      speed    CPU/tick   fresh    recorded  walking")
    if old is not None:
        print(line("old", old))
    print(line("new", new))
    print("  share of one core per process while walking (CPU per tick):")
    if old is not None:
        print(shares("old", old))
    print(shares("new", new))
    if old is not None:
        print(
            f"  new / old: speed x{new.speed / old.speed:.2f}, "
            f"CPU per tick x{new.cpu_per_tick_s / old.cpu_per_tick_s:.2f}"
        )
    per_tick, in_blocks = recorder_cpu_per_tick()
    print(
        f"recorder's own work per tick, in process (decode + MCAP + Foxglove channels): "
        f"per-tick messages {per_tick * 1e6:.0f} us, blocks {in_blocks * 1e6:.0f} us "
        f"(x{in_blocks / per_tick:.2f}), load {os.getloadavg()[0]:.1f}"
    )


if __name__ == "__main__":
    main()
