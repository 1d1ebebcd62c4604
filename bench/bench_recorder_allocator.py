"""The recorder's resident memory under a 5x stack's stream with both cores busy, by allocator.

A router, the real recorder service and a publisher process putting a robot tick (state and
joints) and a joint command every 1 ms of wall time, in blocks of 10 (what a 5x stack sends),
while two busy loops load the 2 cores. The recorder's RSS is read every 10 s; one run on
glibc's malloc, one with jemalloc preloaded (skipped when it is not installed). Run with
``--minutes`` to change the length of each run (default 2).
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time

from bench.bench_stack import free_port
from bench.proc_stats import rss_mib
from schemas.rates import JOINT_COMMAND_PERIOD_S
from services.common.allocator import jemalloc_environment, jemalloc_installed

TICK_S = JOINT_COMMAND_PERIOD_S
WALL_TICK_S = 0.001  # 5x


def publish(router: str, seconds: float) -> None:
    """The publisher process: what a stack sends the recorder per tick, paced to 5x: the
    robot's ticks and the pattern generator's commands in blocks of ROBOT_TICKS_PER_BLOCK."""
    from bench.bench_bus import robot_state
    from robot_sim import model
    from robot_sim.kinematics import standing_joint_angles
    from schemas import (
        JOINT_COMMANDS_KEY,
        ROBOT_TICKS_KEY,
        ROBOT_TICKS_PER_BLOCK,
        CommandTick,
        JointCommand,
        JointCommands,
        RobotTick,
        RobotTicks,
    )
    from services.common.bus import ZenohBus
    from services.common.zenoh_config import build_zenoh_config

    standing = tuple(float(a) for a in standing_joint_angles())
    still = (0.0,) * model.NUM_JOINTS
    config = build_zenoh_config(mode="client", connect=[router], multicast_scouting=False)
    with ZenohBus(config) as bus:
        start, tick = time.monotonic(), 0
        ticks: list[RobotTick] = []
        commands: list[CommandTick] = []
        while time.monotonic() - start < seconds:
            t = tick * TICK_S
            state = robot_state(tick).model_copy(update={"t": t})
            ticks.append(RobotTick(state=state, positions=standing, velocities=still, age_s=0.0))
            command = JointCommand(t=t, positions=standing, seq=tick)
            commands.append(CommandTick(command=command, age_s=0.0))
            if len(ticks) == ROBOT_TICKS_PER_BLOCK:
                bus.publish(ROBOT_TICKS_KEY, RobotTicks(t=t, ticks=tuple(ticks)))
                bus.publish(JOINT_COMMANDS_KEY, JointCommands(t=t, ticks=tuple(commands)))
                ticks, commands = [], []
            tick += 1
            time.sleep(max(0.0, start + tick * WALL_TICK_S - time.monotonic()))


def run(minutes: float, env: dict[str, str]) -> tuple[list[float], str]:
    """The recorder's RSS every 10 s (MiB), and its last log lines."""
    router = f"tcp/127.0.0.1:{free_port()}"
    # The router below is open: the recorder must not present railstep up's credentials.
    client = ["--mode", "client", "--connect", router, "--no-multicast-scouting", "--insecure"]
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    with tempfile.TemporaryDirectory() as logs:
        started = [
            subprocess.Popen([sys.executable, "-m", "services.router", "--listen", router], **quiet)
        ]
        try:
            time.sleep(1.0)
            recorder = subprocess.Popen(
                [sys.executable, "-m", "operator_cli.cli", "recorder", "--log-dir", logs, *client],
                env={**os.environ, **env}, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                text=True,
            )  # fmt: skip
            started.append(recorder)
            time.sleep(3.0)
            started += [subprocess.Popen(["bash", "-c", "while :; do :; done"]) for _ in range(2)]
            publisher = subprocess.Popen(
                [sys.executable, "-m", "bench.bench_recorder_allocator", "--publish", router,
                 str(minutes * 60)],
            )  # fmt: skip
            series = []
            while publisher.poll() is None:
                time.sleep(10.0)
                series.append(rss_mib(recorder.pid))
        finally:
            for process in reversed(started):
                process.send_signal(signal.SIGINT if process.args[0] == sys.executable else 9)
            for process in started:
                process.wait(timeout=30)
        return series, recorder.stderr.read()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--minutes", type=float, default=2.0)
    parser.add_argument("--publish", nargs=2, metavar=("ROUTER", "SECONDS"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv if argv is not None else sys.argv[1:])
    if args.publish:
        publish(args.publish[0], float(args.publish[1]))
        return
    print(f"recorder RSS (MiB) fed 3,000 messages/s for {args.minutes:g} min, both cores busy")
    allocators = {"glibc malloc": {"LD_PRELOAD": ""}}
    if jemalloc_installed():
        allocators["jemalloc"] = jemalloc_environment({})
    else:
        print("  jemalloc: not installed (libjemalloc2), not measured")
    for name, env in allocators.items():
        series, log = run(args.minutes, env)
        behind = [line.split(" INFO ")[-1] for line in log.splitlines() if "at most" in line]
        first, last = series[0], series[-1]
        print(f"  {name:12s} {first:5.1f} -> {last:5.1f} ({last - first:+.1f}), "
              f"max {max(series):.1f}; {behind[-1] if behind else ''}")  # fmt: skip


if __name__ == "__main__":
    main()
