"""Soak (slow suite, `make soak`): `railstep up` for an hour of simulated time at 5x real time
with a random world target every 2-6 s, watched over Zenoh (the robot's view, as the api and
the monitor watch it) and REST: the robot never falls (no recorded state of any tick), no
service is restarted, every service's private memory (RssAnon) stays flat (< 5% growth after
warm-up; zenoh's shared-memory pools, RssShmem, fill up to their 16 MiB and are printed apart),
and the MCAP recording is complete -- every 5 ms robot state from the first the recorder heard
to the robot's last. RAILSTEP_SOAK_S (simulated s) and RAILSTEP_SOAK_SPEED shorten or speed it;
RAILSTEP_SOAK_LAG passes ``--command-lag`` to ``railstep up`` (unset: up's default).

The figures (speed reached, memory per service, message counts, the robot's exit line with its
control-link pipeline account) are printed, the robot's line also when the soak fails.
"""

from __future__ import annotations

import json
import math
import os
import random
import re
import time
from pathlib import Path

import pytest

from bench.proc_stats import cpu_seconds
from schemas import ROBOT_VIEW_KEY
from services.common.bus import ZenohBus
from services.common.mcap_log import is_complete
from tests.processes import memory_kib
from tests.test_stack_e2e import Stack

SOAK_S = float(os.environ.get("RAILSTEP_SOAK_S", "3600"))
SOAK_SPEED = float(os.environ.get("RAILSTEP_SOAK_SPEED", "5"))
SOAK_LAG = os.environ.get("RAILSTEP_SOAK_LAG")  # ticks of command lag, or None
WARM_UP_S = max(60.0, 0.1 * SOAK_S)  # simulated s before the memory baseline
TARGET_EVERY_S = (2.0, 6.0)  # simulated s between two targets
TARGET_RADIUS_M = 0.8  # world targets drawn uniformly in this disc, yaw uniform
MEMORY_GROWTH = 0.05
TICK_S = 0.005

pytestmark = [pytest.mark.slow, pytest.mark.timeout(int(SOAK_S) + 900)]


class LatestState:
    """Robot time and fall flag of the newest robot view (keeps nothing else)."""

    def __init__(self) -> None:
        self.t = -1.0
        self.fallen_at: float | None = None

    def __call__(self, _key: str, state) -> None:  # type: ignore[no-untyped-def]
        self.t = max(self.t, state.t)
        if state.fallen and self.fallen_at is None:
            self.fallen_at = state.t


def random_target(rng: random.Random) -> dict:
    r, a = TARGET_RADIUS_M * math.sqrt(rng.random()), rng.uniform(-math.pi, math.pi)
    return {"x": r * math.cos(a), "y": r * math.sin(a), "theta": rng.uniform(-3.1, 3.1)}


def test_an_hour_of_random_targets_at_5x_no_fall_no_restart_flat_memory_complete_mcap(
    tmp_path, record_property
):
    lag = () if SOAK_LAG is None else ("--command-lag", SOAK_LAG)
    stack = Stack(tmp_path, speed=SOAK_SPEED, up_args=lag, spares=True)
    latest = LatestState()
    try:
        stack.wait_healthy()
        pids = stack.children()
        with ZenohBus(stack.bus_config()) as bus:
            # The view, not every tick's state: a watcher of railstep/robot/state makes the
            # robot publish it 200 times a second of robot time through the router, load that
            # is no part of the stack (the MCAP check below looks at every tick's state).
            bus.subscribe(ROBOT_VIEW_KEY, latest)
            stack.wait(lambda: latest.t >= 0.0)
            rng = random.Random(20261213)
            wall0, sim0 = time.monotonic(), latest.t
            baseline: dict[str, int] | None = None
            cpu0: tuple[float, dict[str, float]] | None = None  # robot s, CPU s per process
            peak: dict[str, int] = {}
            next_target, next_check, targets = latest.t, time.monotonic(), 0
            while latest.t < SOAK_S:
                assert latest.fallen_at is None, f"fell at {latest.fallen_at:.2f} s"
                if latest.t >= next_target:
                    status, body = stack.post("/target", random_target(rng))
                    assert status == 202, body
                    targets += 1
                    next_target = latest.t + rng.uniform(*TARGET_EVERY_S)
                if time.monotonic() >= next_check:
                    assert stack.children() == pids, "a service was restarted"
                    rss = {name: memory_kib(pid)[0] for name, pid in pids.items()}
                    if baseline is None and latest.t >= WARM_UP_S:
                        baseline = rss
                        cpu0 = latest.t, cpu_by_process(stack, pids)
                    peak = {n: max(peak.get(n, 0), v) for n, v in rss.items()}
                    next_check = time.monotonic() + 10.0
                time.sleep(0.05)
            wall, sim = time.monotonic() - wall0, latest.t - sim0
            final = {name: memory_kib(pid)[0] for name, pid in pids.items()}
            cpu1 = latest.t, cpu_by_process(stack, pids)
            shared = {name: memory_kib(pid)[1] for name, pid in pids.items()}
            assert stack.children() == pids, "a service was restarted"
    finally:
        if stack.process.poll() is None:
            stack.stop()
        up_stdout = stack.process.stdout.read()
        print("".join(f"\n  {line}" for line in up_stdout.splitlines() if "robot: stopped" in line))
    assert latest.fallen_at is None, f"fell at {latest.fallen_at:.2f} s"
    assert baseline is not None
    print(f"\nsoak: {sim:.0f} s simulated in {wall:.0f} s wall = {sim / wall:.2f}x, "
          f"{targets} targets, 0 falls, 0 restarts")  # fmt: skip
    growth = {n: final[n] / baseline[n] - 1.0 for n in pids}
    for name in sorted(pids):
        print(f"  {name:18s} private {baseline[name] / 1024:7.1f} MiB after warm-up -> "
              f"{final[name] / 1024:7.1f} MiB at the end ({100 * growth[name]:+.1f}%), "
              f"peak {peak[name] / 1024:.1f} MiB; "
              f"shared {shared[name] / 1024:.1f} MiB")  # fmt: skip
    print_cpu_per_tick(cpu0, cpu1)
    record_property("soak_speed", sim / wall)
    record_property("soak_rss_growth", json.dumps(growth))
    check_recording_complete(stack.log_dir, up_stdout)
    assert max(growth.values()) < MEMORY_GROWTH, growth


def cpu_by_process(stack: Stack, pids: dict[str, int]) -> dict[str, float]:
    """CPU s (user + system) each service and `railstep up` itself have used so far."""
    return {"up": cpu_seconds(stack.process.pid)} | {n: cpu_seconds(p) for n, p in pids.items()}


def print_cpu_per_tick(
    start: tuple[float, dict[str, float]] | None, end: tuple[float, dict[str, float]]
) -> None:
    """CPU per 5 ms robot tick (ms) after warm-up, summed over the stack and per process."""
    if start is None:
        return
    ticks = (end[0] - start[0]) / TICK_S
    used = {name: (end[1][name] - start[1][name]) / ticks * 1e3 for name in end[1]}
    parts = ", ".join(f"{n} {ms:.3f}" for n, ms in sorted(used.items(), key=lambda i: -i[1]))
    print(f"  CPU per tick after warm-up: {sum(used.values()):.3f} ms ({parts})")


def check_recording_complete(log_dir: Path, up_stdout: str) -> None:
    """Every file finished; every robot tick from the first recorded to the robot's last, and
    none of them fallen."""
    from mcap.reader import make_reader

    paths = sorted(log_dir.glob("*.mcap"))
    assert paths and all(is_complete(p) for p in paths), paths
    ticks: set[int] = set()
    fallen: list[float] = []
    counts: dict[str, int] = {}
    for path in paths:
        with path.open("rb") as stream:
            for _schema, channel, message in make_reader(stream).iter_messages():
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
                if channel.topic == "railstep/robot/state":
                    state = json.loads(message.data)
                    ticks.add(round(state["t"] / TICK_S))
                    if state["fallen"]:
                        fallen.append(state["t"])
    last = int(re.search(r"after (\d+) ticks", up_stdout).group(1))
    states = counts["railstep/robot/state"]
    print(f"  MCAP: {len(paths)} file(s), {sum(counts.values())} messages; "
          f"robot states {states} for ticks {min(ticks)}-{max(ticks)}")  # fmt: skip
    assert max(ticks) == last
    assert not fallen, f"a recorded state is fallen at {min(fallen):.3f} s"
    assert len(ticks) == max(ticks) - min(ticks) + 1, "robot states missing from the recording"
    assert min(ticks) * TICK_S < 1.0, "the recorder heard the robot from its first second"


@pytest.mark.parametrize("seed", [11, 12])
def test_an_hour_of_the_soak_targets_in_lockstep_never_falls(seed: int) -> None:
    """The same kind of target stream through the service cores in one process: repeatable,
    so a fall here is a walking bug to replay (seeds 11 and 12 fell at 400 s and 2844 s before
    a late 'stay put' answer stopped being refused)."""
    from tests.lockstep import Lockstep

    pybullet_backend = pytest.importorskip("robot_sim.pybullet_backend")
    backend = pybullet_backend.PyBulletBackend()
    try:
        stack, state = walk_random_targets(Lockstep(backend), seed, SOAK_S)
    finally:
        backend.close()
    assert not state.fallen, f"fell at {state.t:.2f} s"
    assert stack.core.counters.holds == 0


def walk_random_targets(stack, seed: int, seconds: float):  # type: ignore[no-untyped-def]
    """Drive ``stack`` (a tests.lockstep.Lockstep) with the soak's random world targets
    (``seed``) for ``seconds`` of robot time or until it falls: (stack, its last state)."""
    from schemas import Target

    rng = random.Random(seed)
    state = stack.tick()
    while stack.t < seconds and not state.fallen:
        stack.send_target(Target(t=stack.t, frame="world", source="soak", **random_target(rng)))
        state = stack.run(rng.uniform(*TARGET_EVERY_S))
    return stack, state
