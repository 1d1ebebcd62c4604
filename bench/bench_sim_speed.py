"""How fast simulated time runs when the robot and its pattern generator talk over Zenoh.

0. The PyBullet robot alone, unpaced, standing (no pattern generator): the ceiling of any
   stack on this machine, since its loop is serial.
1. Router + pattern generator + PyBullet robot unpaced (`--speed 0`), strict lockstep
   (`--command-lag 0`: each tick waits for the answer to the state it just published) and one
   tick of lag (the default: the physics step overlaps the pattern generator's work), one
   after the other in one run.
2. The whole `railstep up --speed 5` (recorder included) walking to a new target every 5 s.

Printed: ticks per wall second and the multiple of real time (200 ticks/s = 1x), and for the
whole stack each service's CPU (from /proc) as a share of one core, its CPU per tick and the
cores that 5x (1000 ticks/s) would take at that cost.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

from bench.bench_stack import free_port, post, wait_healthy
from bench.proc_stats import cpu_seconds, parent_pid

SECONDS = 20.0
TICKS_PER_S = 200.0
REPORT = re.compile(r"after (\d+) ticks in ([\d.]+) s")


def robot_rate(report: str) -> float:
    ticks, wall = REPORT.search(report).groups()
    return int(ticks) / float(wall)


def client(router: str) -> list[str]:
    return ["--mode", "client", "--connect", router, "--no-multicast-scouting", "--insecure"]


def unpaced_pair(lag: int | None) -> float:
    """Ticks/s of an unpaced robot answered with `lag` ticks of command lag; None: no
    pattern generator at all (the robot stands on its own)."""
    router = f"tcp/127.0.0.1:{free_port()}"
    cli = [sys.executable, "-m", "operator_cli.cli"]
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    helpers = [
        subprocess.Popen([sys.executable, "-m", "services.router", "--listen", router], **quiet)
    ]
    try:
        time.sleep(1.0)
        if lag is not None:
            helpers.append(subprocess.Popen([*cli, "pattern-generator", *client(router)], **quiet))
            time.sleep(2.0)
        robot = subprocess.Popen(
            [*cli, "robot", "--speed", "0", "--command-lag", str(lag or 0), *client(router)],
            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
        )  # fmt: skip
        time.sleep(SECONDS)
        robot.send_signal(signal.SIGINT)
        return robot_rate(robot.communicate(timeout=20)[0])
    finally:
        for process in reversed(helpers):
            process.send_signal(signal.SIGINT)
            process.wait(timeout=20)


def cpu_seconds_by_service(parent: int) -> dict[str, float]:
    """User + system CPU time (s) of each process `railstep up` (pid ``parent``) started."""
    found = {}
    for entry in Path("/proc").iterdir():
        try:
            if not entry.name.isdigit() or parent_pid(entry.name) != parent:
                continue
            words = [w.decode() for w in (entry / "cmdline").read_bytes().split(b"\0") if w]
            if "services.router" in words:
                name = "router"
            elif "operator_cli.cli" in words:
                name = words[words.index("operator_cli.cli") + 1]
            else:
                continue
            found[name] = cpu_seconds(entry.name)
        except (OSError, ValueError):  # the process ended meanwhile
            continue
    return found


def whole_stack(speed: float) -> tuple[float, dict[str, float]]:
    """Ticks per wall second, and each service's share of one core while walking."""
    router, port = f"tcp/127.0.0.1:{free_port()}", free_port()
    up = subprocess.Popen(
        [sys.executable, "-m", "operator_cli.cli", "up", "--speed", str(speed), "--port",
         str(port), "--router", router, "--log-dir", "/tmp/railstep-bench-logs"],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    url = f"http://127.0.0.1:{port}"
    try:
        wait_healthy(url)
        before, started = cpu_seconds_by_service(up.pid), time.monotonic()
        for k in range(int(SECONDS / 5)):
            post(url + "/target", {"x": 0.4 * (k % 2), "y": 0.1 * k, "theta": 0.8 * k})
            time.sleep(5.0)
        after, wall = cpu_seconds_by_service(up.pid), time.monotonic() - started
    finally:
        up.send_signal(signal.SIGINT)
        out = up.communicate(timeout=30)[0]
    shares = {name: (after[name] - before.get(name, 0.0)) / wall for name in sorted(after)}
    return robot_rate(out), shares


def main() -> None:
    alone = unpaced_pair(None)
    print(f"simulated robot alone, unpaced: {alone:6.0f} ticks/s = {alone / TICKS_PER_S:.2f}x")
    print("simulated robot + pattern generator over zenoh, unpaced (ticks/s, x real time)")
    rates = {lag: unpaced_pair(lag) for lag in (0, 1)}
    for lag, rate in rates.items():
        print(f"  command lag {lag} tick: {rate:6.0f} ticks/s = {rate / TICKS_PER_S:.2f}x")
    print(f"  lag 1 / lag 0: {rates[1] / rates[0]:.2f}")
    rate, shares = whole_stack(5.0)
    print(f"railstep up --speed 5, walking: {rate:.0f} ticks/s = {rate / TICKS_PER_S:.2f}x")
    print(f"  CPU, share of one core ({sum(shares.values()):.0%} of {os.cpu_count()} cores):")
    for name, share in shares.items():
        print(f"    {name:18s} {share:5.0%}")
    per_tick = sum(shares.values()) / rate
    cores = per_tick * 5 * TICKS_PER_S
    print(f"  CPU per tick {per_tick * 1e3:.2f} ms: 5x (1000 ticks/s) would take {cores:.1f} "
          f"cores, the robot's serial loop {alone_share(alone):.0%} of one")  # fmt: skip


def alone_share(alone_rate: float) -> float:
    """Share of one core the robot's own serial loop takes at 5x (it ran one core flat out)."""
    return 5 * TICKS_PER_S / alone_rate


if __name__ == "__main__":
    main()
