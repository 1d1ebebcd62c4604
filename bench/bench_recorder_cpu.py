"""The recorder's CPU per 5 ms robot tick (issue 16), old code against new in one run.

One open zenoh router on loopback, two recorder processes side by side on it (the baseline
commit checked out into a temporary git worktree, run with its own code; and this tree), both
recording the same synthetic stream: real RobotTicks and JointCommands blocks of
ROBOT_TICKS_PER_BLOCK ticks each (full-precision floats, as the simulation sends them), put
at RAILSTEP_RECORDER_CPU_TICKS_PER_S ticks/s (default 1000: a 5x stack) from this process.
Foxglove channels on, zstd, as `railstep up` runs it.

Printed for each recorder: CPU per tick (ms, from /proc over the steady part of the run), its
share of one core, the share of the ticks put that its MCAP holds (robot states, joint states
and joint commands), and the file's size; then new / old, with the load average (the machine
may be shared: compare the ratio).

RAILSTEP_RECORDER_CPU_BASELINE (a commit, default 2527022: main before this work) and
RAILSTEP_RECORDER_CPU_SECONDS (default 20) choose the run.
"""

from __future__ import annotations

import os
import random
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from mcap.reader import make_reader

from bench.bench_stack import free_port
from bench.proc_stats import cpu_seconds

BASELINE = os.environ.get("RAILSTEP_RECORDER_CPU_BASELINE", "2527022")
SECONDS = float(os.environ.get("RAILSTEP_RECORDER_CPU_SECONDS", "20"))
TICKS_PER_S = float(os.environ.get("RAILSTEP_RECORDER_CPU_TICKS_PER_S", "1000"))
WARM_UP_S = 3.0
REPO = Path(__file__).resolve().parent.parent
TICK_S = 0.005  # robot time per tick


def synthetic_blocks(blocks: int) -> list[tuple[bytes, bytes]]:
    """``blocks`` (RobotTicks, JointCommands) pairs as JSON payloads, consecutive ticks of a
    robot walking (random but full-precision values, as the simulation sends)."""
    from schemas import (
        ROBOT_TICKS_PER_BLOCK,
        CommandTick,
        Contacts,
        JointCommand,
        JointCommands,
        RobotState,
        RobotTick,
        RobotTicks,
    )

    rng = random.Random(16)

    def values(n: int, scale: float) -> tuple[float, ...]:
        return tuple(rng.uniform(-scale, scale) for _ in range(n))

    out = []
    k = 0
    for _ in range(blocks):
        ticks, commands = [], []
        for i in range(ROBOT_TICKS_PER_BLOCK):
            t = round(k * TICK_S, 6)
            state = RobotState(
                t=t,
                base=values(6, 0.5),
                left_foot=values(4, 0.3),
                right_foot=values(4, 0.3),
                contacts=Contacts(left=True, right=k % 2 == 0),
                cop=None if k % 7 == 0 else values(2, 0.2),
                fallen=False,
                step=k // 100,
                walking=True,
            )
            age = round((ROBOT_TICKS_PER_BLOCK - 1 - i) * TICK_S / 5, 6)
            ticks.append(
                RobotTick(state=state, positions=values(12, 1.0), velocities=values(12, 3.0),
                          age_s=age)
            )  # fmt: skip
            command = JointCommand(t=t, positions=values(12, 1.0), seq=k, step=k // 100)
            commands.append(CommandTick(command=command, age_s=age))
            k += 1
        robot = RobotTicks(t=ticks[-1].state.t, ticks=tuple(ticks))
        joint = JointCommands(t=commands[-1].command.t, ticks=tuple(commands))
        out.append((robot.model_dump_json().encode(), joint.model_dump_json().encode()))
    return out


@dataclass(frozen=True)
class RecorderFigures:
    """One recorder's run: CPU s per tick, share of one core, share of the ticks recorded,
    file size (bytes)."""

    cpu_per_tick_s: float
    core_share: float
    recorded_share: float
    file_bytes: int


def start_recorder(code: Path, router: str, log_dir: Path) -> subprocess.Popen:
    """The recorder of the tree ``code`` (its own code on PYTHONPATH), a client of ``router``."""
    env = {**os.environ, "PYTHONPATH": str(code), "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen(
        [sys.executable, "-m", "services.recorder", "--log-dir", str(log_dir), "--insecure",
         "--mode", "client", "--connect", router, "--no-multicast-scouting"],
        cwd=code, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip


def recorded_ticks(log_dir: Path) -> tuple[int, int]:
    """(the fewest messages of the three per-tick channels, bytes) in ``log_dir``'s MCAPs."""
    topics = ("railstep/robot/state", "railstep/joint/state", "railstep/joint/command")
    counts = dict.fromkeys(topics, 0)
    size = 0
    for path in log_dir.glob("*.mcap"):
        size += path.stat().st_size
        with path.open("rb") as stream:
            summary = make_reader(stream).get_summary()
        if summary is None or summary.statistics is None:
            continue
        for channel_id, count in summary.statistics.channel_message_counts.items():
            topic = summary.channels[channel_id].topic
            if topic in counts:
                counts[topic] += count
    return min(counts.values()), size


def baseline_tree(into: Path) -> Path:
    """The baseline commit checked out (detached) at ``into``."""
    subprocess.run(
        ["git", "-C", str(REPO), "worktree", "add", "--detach", str(into), BASELINE],
        check=True, capture_output=True,
    )  # fmt: skip
    return into


def run(
    trees: dict[str, Path], seconds: float = SECONDS
) -> tuple[dict[str, RecorderFigures], float]:
    """Every recorder of ``trees`` (name: code) on one router, fed the same stream for
    ``seconds`` after a warm-up; their figures and the 1-minute load average at the end."""
    from schemas import JOINT_COMMANDS_KEY, ROBOT_TICKS_KEY, ROBOT_TICKS_PER_BLOCK
    from services.common.bus import ZenohBus
    from services.common.zenoh_config import build_zenoh_config

    block_period_s = ROBOT_TICKS_PER_BLOCK / TICKS_PER_S
    blocks = synthetic_blocks(int((seconds + WARM_UP_S) / block_period_s) + 1)
    router = f"tcp/127.0.0.1:{free_port()}"
    work = Path(tempfile.mkdtemp(prefix="railstep-recorder-cpu-"))
    router_process = subprocess.Popen(
        [sys.executable, "-m", "services.router", "--listen", router],
        cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    recorders: dict[str, subprocess.Popen] = {}
    try:
        time.sleep(1.0)
        for name, code in trees.items():
            recorders[name] = start_recorder(code, router, work / name)
        config = build_zenoh_config(mode="client", connect=[router], multicast_scouting=False)
        with ZenohBus(config) as bus:
            deadline = time.monotonic() + 30
            while not bus.wait_for_services(["recorder"], 1.0) and time.monotonic() < deadline:
                pass
            time.sleep(3.0)  # both recorders up and subscribed (liveliness says one is)
            before: dict[str, float] = {}
            started = time.monotonic()
            measured_from = started + WARM_UP_S
            measured_blocks = 0
            for index, (robot, joint) in enumerate(blocks):
                due = started + index * block_period_s
                pause = due - time.monotonic()
                if pause > 0:
                    time.sleep(pause)
                if not before and time.monotonic() >= measured_from:
                    before = {name: cpu_seconds(p.pid) for name, p in recorders.items()}
                    window_start = time.monotonic()
                bus.publish_raw(ROBOT_TICKS_KEY, robot)
                bus.publish_raw(JOINT_COMMANDS_KEY, joint)
                if before:
                    measured_blocks += 1
            time.sleep(0.5)  # the last blocks written
            after = {name: cpu_seconds(p.pid) for name, p in recorders.items()}
            wall = time.monotonic() - window_start
            load = os.getloadavg()[0]
        for process in recorders.values():
            process.terminate()
        for process in recorders.values():
            process.wait(timeout=60)
        ticks = measured_blocks * ROBOT_TICKS_PER_BLOCK
        figures = {}
        for name in trees:
            recorded, size = recorded_ticks(work / name)
            used = after[name] - before[name]
            figures[name] = RecorderFigures(
                cpu_per_tick_s=used / ticks,
                core_share=used / wall,
                recorded_share=recorded / (len(blocks) * ROBOT_TICKS_PER_BLOCK),
                file_bytes=size,
            )
        return figures, load
    finally:
        for process in [*recorders.values(), router_process]:
            if process.poll() is None:
                process.kill()
                process.wait()
        shutil.rmtree(work, ignore_errors=True)


def main() -> None:
    """Old and new recorder side by side on one stream, then the ratio."""
    into = Path(tempfile.mkdtemp(prefix="railstep-recorder-baseline-")) / "tree"
    trees = {}
    try:
        trees["old"] = baseline_tree(into)
    except (OSError, subprocess.CalledProcessError) as error:
        print(f"no baseline tree ({error}): the new recorder alone")
    trees["new"] = REPO
    try:
        figures, load = run(trees)
    finally:
        if "old" in trees:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(into)],
                           capture_output=True)  # fmt: skip
    print(
        f"recorder fed {TICKS_PER_S:g} ticks/s in blocks for {SECONDS:g} s "
        f"(old = {BASELINE}), load {load:.1f}:"
    )
    print("  path   CPU/tick   core    recorded   file")
    for name, f in figures.items():
        print(
            f"  {name:5}  {f.cpu_per_tick_s * 1e3:6.3f} ms  {100 * f.core_share:4.0f}%  "
            f"{100 * f.recorded_share:7.2f}%  {f.file_bytes / 1e6:6.1f} MB"
        )
    if "old" in figures:
        ratio = figures["old"].cpu_per_tick_s / figures["new"].cpu_per_tick_s
        print(f"  old / new CPU per tick: x{ratio:.2f}")


if __name__ == "__main__":
    main()
