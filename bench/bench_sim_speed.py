"""How fast simulated time runs when the robot and its pattern generator talk over Zenoh or over
the control link (the unix socket that bypasses the router, `services/common/control_link.py`).

0. The PyBullet robot alone, unpaced, standing (no pattern generator): the ceiling of any
   stack on this machine, since its loop is serial.
1. Router + pattern generator + PyBullet robot unpaced (`--speed 0`), in strict lockstep
   (`--command-lag 0`: each tick waits for the answer to the state it just sent) and with one
   tick of lag (the physics step overlaps the pattern generator's work), each over zenoh
   (`--control-link off`) and over the control link, interleaved in one run (A/B on the same
   load). Measured over a window after start-up: ticks per wall second, the robot's share of
   fresh commands (computed from a state at most one tick old, its exit line), on the link
   the share of ticks that executed exactly the answer to the state `lag` ticks back and the
   answers superseded (the pipeline's account, its exit line), and the CPU per tick of robot,
   pattern generator and router (from /proc).
2. The whole `railstep up --speed 5` (recorder included) walking to a new target every 5 s,
   over zenoh and over the control link at up's default lag, then over the link at lag 0 and
   lag 1 side by side.

Printed: ticks per wall second and the multiple of real time (200 ticks/s = 1x), CPU per tick,
the link / zenoh ratios, and for the whole stack each service's CPU as a share of one core and
the cores that 5x (1000 ticks/s) would take at that cost.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from bench.bench_stack import free_port, post, wait_healthy
from bench.proc_stats import cpu_seconds, parent_pid
from schemas import JOINT_COMMAND_PERIOD_S as TICK_S
from schemas import ROBOT_VIEW_KEY, RobotState
from services.common.bus import ZenohBus
from services.common.zenoh_config import build_zenoh_config
from services.supervisor.spare import is_spare

SECONDS = 20.0
TICKS_PER_S = 200.0
REPORT = re.compile(r"after (\d+) ticks in ([\d.]+) s")


def robot_rate(report: str) -> float:
    ticks, wall = REPORT.search(report).groups()
    return int(ticks) / float(wall)


def client(router: str) -> list[str]:
    return ["--mode", "client", "--connect", router, "--no-multicast-scouting", "--insecure"]


WARMUP_S = 2.0  # after the robot's first state: the link is up, the caches warm
FRESH = re.compile(r"fresh commands (\d+)/(\d+) ticks")
PIPELINE = re.compile(r"tick\(s\) back on (\d+)/(\d+) ticks .* (\d+) superseded")


@dataclass
class Pipeline:
    """The robot exit line's control-link account: share of due ticks that executed exactly
    their answer (1.0 with none due, or the link off: then `superseded` is None)."""

    on_time: float = 1.0
    superseded: int | None = None

    def __str__(self) -> str:
        if self.superseded is None:
            return "no link"
        return f"on time {self.on_time:.2%}, superseded {self.superseded}"


def pipeline_of(report: str) -> Pipeline:
    """The robot exit line's pipeline account."""
    match = PIPELINE.search(report)
    if match is None:
        return Pipeline()
    on_time, due, superseded = (int(g) for g in match.groups())
    return Pipeline(on_time / due if due else 1.0, superseded)


@dataclass
class PairRun:
    """One unpaced run: ticks per wall s over the window, the robot's fresh-command share (whole
    run), CPU ms per tick of each process over the window."""

    rate: float
    fresh: float
    cpu_ms: dict[str, float]
    pipeline: Pipeline

    @property
    def cpu_total_ms(self) -> float:
        return sum(self.cpu_ms.values())


def fresh_share(report: str) -> float:
    """The robot exit line's share of ticks with a fresh command (1.0 with none commanded)."""
    match = FRESH.search(report)
    if match is None or int(match[2]) == 0:
        return 1.0
    return int(match[1]) / int(match[2])


class NewestTime:
    """The robot time (s) of the newest view heard."""

    def __init__(self) -> None:
        self.t = -1.0

    def __call__(self, _key: str, state: RobotState) -> None:
        self.t = max(self.t, state.t)


def unpaced_pair(lag: int | None, link: bool = False) -> PairRun:
    """An unpaced robot answered with `lag` ticks of command lag by a pattern generator over the
    control link (`link`) or zenoh; lag None: no pattern generator (the robot stands alone)."""
    router = f"tcp/127.0.0.1:{free_port()}"
    state = tempfile.mkdtemp(prefix="railstep-bench-state-")  # the link's private directory
    flags = [*client(router), "--state-dir", state, "--control-link", "auto" if link else "off"]
    cli = [sys.executable, "-m", "operator_cli.cli"]
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    processes = {
        "router": subprocess.Popen(
            [sys.executable, "-m", "services.router", "--listen", router], **quiet
        )
    }
    bus = ZenohBus(build_zenoh_config(mode="client", connect=[router], multicast_scouting=False))
    try:
        newest = NewestTime()
        bus.subscribe(ROBOT_VIEW_KEY, newest)
        if lag is not None:
            processes["pattern-generator"] = subprocess.Popen(
                [*cli, "pattern-generator", *flags], **quiet
            )
            time.sleep(2.0)
        robot = processes["robot"] = subprocess.Popen(
            [*cli, "robot", "--speed", "0", "--command-lag", str(lag or 0), *flags],
            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
        )  # fmt: skip
        while newest.t < 0 and robot.poll() is None:
            time.sleep(0.1)
        time.sleep(WARMUP_S)
        t0, cpu0 = newest.t, {name: cpu_seconds(p.pid) for name, p in processes.items()}
        wall0 = time.monotonic()
        time.sleep(SECONDS)
        t1, cpu1 = newest.t, {name: cpu_seconds(p.pid) for name, p in processes.items()}
        wall = time.monotonic() - wall0
        robot.send_signal(signal.SIGINT)
        report = robot.communicate(timeout=20)[0]
    finally:
        bus.close()
        for process in reversed(processes.values()):
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
                process.wait(timeout=20)
        shutil.rmtree(state, ignore_errors=True)
    ticks = max(1.0, (t1 - t0) / TICK_S)
    cpu_ms = {name: (cpu1[name] - cpu0[name]) / ticks * 1e3 for name in processes}
    return PairRun(ticks / wall, fresh_share(report), cpu_ms, pipeline_of(report))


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
            if not is_spare(entry.name, name):  # a warm spare waits: not the service
                found[name] = cpu_seconds(entry.name)
        except (OSError, ValueError):  # the process ended meanwhile
            continue
    return found


def whole_stack(
    speed: float, link: bool = True, lag: int | None = None
) -> tuple[float, dict[str, float], float, Pipeline]:
    """Ticks per wall second, each service's share of one core while walking, the robot's
    fresh-command share and its pipeline account, over the control link (`link`, the default)
    or zenoh, at `lag` ticks of command lag (None: up's default)."""
    router, port = f"tcp/127.0.0.1:{free_port()}", free_port()
    lag_flags = [] if lag is None else ["--command-lag", str(lag)]
    up = subprocess.Popen(
        [sys.executable, "-m", "operator_cli.cli", "up", "--speed", str(speed), "--port",
         str(port), "--router", router, "--log-dir", "/tmp/railstep-bench-logs",
         "--control-link", "auto" if link else "off", *lag_flags],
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
    return robot_rate(out), shares, fresh_share(out), pipeline_of(out)


def print_pair(name: str, run: PairRun) -> None:
    cpu = ", ".join(f"{k} {v:.2f}" for k, v in run.cpu_ms.items())
    print(f"  {name:22s} {run.rate:6.0f} ticks/s = {run.rate / TICKS_PER_S:.2f}x, fresh "
          f"{run.fresh:6.1%}, {run.pipeline}, CPU/tick {run.cpu_total_ms:.2f} ms "
          f"({cpu})")  # fmt: skip


def main() -> None:
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    alone = unpaced_pair(None)
    print(f"simulated robot alone, unpaced: {alone.rate:6.0f} ticks/s = "
          f"{alone.rate / TICKS_PER_S:.2f}x, CPU/tick {alone.cpu_ms['robot']:.2f} ms")  # fmt: skip
    print("simulated robot + pattern generator, unpaced: zenoh vs the control link")
    runs: dict[tuple[int, bool], PairRun] = {}
    for lag in (0, 1):
        for link in (False, True):  # interleaved: each pair on the same load
            runs[lag, link] = unpaced_pair(lag, link)
            print_pair(f"lag {lag}, {'control link' if link else 'zenoh'}:", runs[lag, link])
    for lag in (0, 1):
        zenoh, link = runs[lag, False], runs[lag, True]
        print(f"  lag {lag}: link / zenoh ticks/s {link.rate / zenoh.rate:.2f}, CPU per tick "
              f"{link.cpu_total_ms / zenoh.cpu_total_ms:.2f}")  # fmt: skip
    print(f"  lag 1 / lag 0 over the link: {runs[1, True].rate / runs[0, True].rate:.2f}")
    stacks = {link: whole_stack(5.0, link) for link in (False, True)}
    for link, (rate, shares, fresh, pipeline) in stacks.items():
        how = "control link" if link else "zenoh, --control-link off"
        print(f"railstep up --speed 5, walking, {how}: {rate:.0f} ticks/s = "
              f"{rate / TICKS_PER_S:.2f}x, fresh {fresh:.1%}, {pipeline}")  # fmt: skip
        print(f"  CPU, share of one core ({sum(shares.values()):.0%} of {os.cpu_count()} cores):")
        for name, share in shares.items():
            print(f"    {name:18s} {share:5.0%}")
        per_tick = sum(shares.values()) / rate
        cores = per_tick * 5 * TICKS_PER_S
        print(f"  CPU per tick {per_tick * 1e3:.2f} ms: 5x (1000 ticks/s) would take {cores:.1f} "
              f"cores, the robot's serial loop {alone_share(alone.rate):.0%} of one")  # fmt: skip
    (zr, zs, *_), (lr, ls, *_) = stacks[False], stacks[True]
    print(f"  link / zenoh: ticks/s {lr / zr:.2f}, CPU per tick "
          f"{(sum(ls.values()) / lr) / (sum(zs.values()) / zr):.2f}")  # fmt: skip
    lags = {lag: whole_stack(5.0, True, lag) for lag in (0, 1)}  # side by side, one load
    for lag, (rate, shares, fresh, pipeline) in lags.items():
        print(f"railstep up --speed 5 --command-lag {lag}, walking, control link: {rate:.0f} "
              f"ticks/s = {rate / TICKS_PER_S:.2f}x, fresh {fresh:.1%}, {pipeline}, CPU per "
              f"tick {sum(shares.values()) / rate * 1e3:.2f} ms")  # fmt: skip
    print(f"  lag 1 / lag 0, whole stack: ticks/s {lags[1][0] / lags[0][0]:.2f}")


def alone_share(alone_rate: float) -> float:
    """Share of one core the robot's own serial loop takes at 5x (it ran one core flat out)."""
    return 5 * TICKS_PER_S / alone_rate


if __name__ == "__main__":
    main()
