"""The hot path of issue 16, old code path against new in one run: `railstep up --speed 5`
(recorder included) walking to a new target every 5 s, once from the baseline commit (checked
out into a temporary git worktree, run with its own code) and once from this tree.

Printed for each: the multiple of real time (200 ticks/s = 1x), CPU per 5 ms tick summed over
every stack process (from /proc: `railstep up` and all it started), the share of the robot's
commanded ticks that executed a command answering a state at most one tick old (the robot's
own count; the baseline does not count it), and the share of the robot's ticks whose state the
MCAP holds. The machine's load average goes with the figures: compare the ratios.
"""

from __future__ import annotations

import json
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

from mcap.reader import make_reader

from bench.bench_sim_speed import TICKS_PER_S, cpu_seconds_by_service, robot_rate
from bench.bench_stack import free_port, post, wait_healthy
from bench.proc_stats import cpu_seconds

# The last commit before the hot-path redesign (issue 16): the "old path".
BASELINE = os.environ.get("RAILSTEP_HOT_PATH_BASELINE", "5d375ae")
SECONDS = float(os.environ.get("RAILSTEP_HOT_PATH_SECONDS", "20"))
SPEED = 5.0
REPO = Path(__file__).resolve().parent.parent
FRESH = re.compile(r"fresh commands (\d+)/(\d+) ticks")
TICKS = re.compile(r"after (\d+) ticks")


@dataclass(frozen=True)
class StackFigures:
    """One whole-stack run: x real time, CPU per tick (s), fresh and recorded shares."""

    speed: float
    cpu_per_tick_s: float
    fresh_share: float | None
    recorded_share: float
    load: float


def recorded_states(log_dir: Path) -> int:
    """RobotStates in every MCAP file under `log_dir` (distinct robot times)."""
    stamps: set[float] = set()
    for path in log_dir.rglob("*.mcap"):
        with path.open("rb") as stream:
            for _schema, _channel, message in make_reader(stream).iter_messages(
                topics=["railstep/robot/state"]
            ):
                stamps.add(json.loads(message.data)["t"])
    return len(stamps)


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
        before = sum(cpu_seconds_by_service(up.pid).values()) + cpu_seconds(up.pid)
        started = time.monotonic()
        for k in range(max(1, int(seconds / 5))):
            post(url + "/target", {"x": 0.4 * (k % 2), "y": 0.1 * k, "theta": 0.8 * k})
            time.sleep(5.0)
        after = sum(cpu_seconds_by_service(up.pid).values()) + cpu_seconds(up.pid)
        wall, load = time.monotonic() - started, os.getloadavg()[0]
    finally:
        up.send_signal(signal.SIGINT)
        out = up.communicate(timeout=60)[0]
    try:
        rate = robot_rate(out)
        fresh = FRESH.search(out)
        ticks = int(TICKS.search(out).group(1))
        recorded = recorded_states(log_dir)
    finally:
        shutil.rmtree(log_dir, ignore_errors=True)
    return StackFigures(
        speed=rate / TICKS_PER_S,
        cpu_per_tick_s=(after - before) / wall / rate,
        fresh_share=None if fresh is None else int(fresh[1]) / max(1, int(fresh[2])),
        recorded_share=recorded / max(1, ticks),
        load=load,
    )


def baseline_tree(into: Path) -> Path:
    """The baseline commit checked out (detached) at `into`."""
    subprocess.run(
        ["git", "-C", str(REPO), "worktree", "add", "--detach", str(into), BASELINE],
        check=True, capture_output=True,
    )  # fmt: skip
    return into


def line(name: str, figures: StackFigures) -> str:
    fresh = "   n/a" if figures.fresh_share is None else f"{100 * figures.fresh_share:5.1f}%"
    return (
        f"  {name:9s} {figures.speed:5.2f}x   {figures.cpu_per_tick_s * 1e3:5.2f} ms   {fresh}"
        f"   {100 * figures.recorded_share:6.2f}%   load {figures.load:.1f}"
    )


def main() -> None:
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
    print("  path      speed    CPU/tick   fresh    recorded")
    if old is not None:
        print(line("old", old))
    print(line("new", new))
    if old is not None:
        print(
            f"  new / old: speed x{new.speed / old.speed:.2f}, "
            f"CPU per tick x{new.cpu_per_tick_s / old.cpu_per_tick_s:.2f}"
        )


if __name__ == "__main__":
    main()
