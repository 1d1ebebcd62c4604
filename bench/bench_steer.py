"""Steering latency through a real `railstep up` (router, robot at 1x, pattern generator,
navigator, api; no recorder): a stick streamed on railstep/steer, every frame a new stick.

Figures printed:
- Steer published -> the first railstep/milestone reflecting it arrives back here (p50, p99,
  max): an upper bound of the time to the milestone leaving the navigator (it adds the
  milestone's trip through the router back to this process). Goal p99 <= 20 ms.
- Which step a stick change first shapes: 0 = the next step that had not started when it was
  sent (the navigator re-answers that step's request), 1 = the one after (the pattern
  generator had already locked the next step in, `lock_time`), ...; from the feet each step
  request reports after the step before it.
"""

from __future__ import annotations

import math
import os
import signal
import statistics
import subprocess
import sys
import threading
import time
from dataclasses import dataclass

from bench.bench_stack import free_port, wait_healthy
from planar import Pose2, midpoint, relative_pose
from schemas import MILESTONE_KEY, STEER_KEY, STEP_REQUEST_KEY, Milestone, Steer, StepRequest
from services.common.bus import ZenohBus
from services.common.zenoh_config import build_zenoh_config
from services.navigator.robot_params import robot_navigator_params
from services.navigator.steering import stick_scale

STICKS = 300  # distinct sticks sent
PERIOD_S = 0.04  # 25 Hz, within the 50 Hz a stick may stream at
FORWARD = 0.8  # the x axis held; the y axis differs for each stick and identifies it
Y_STEP = 0.0015  # y of stick k is k * Y_STEP (at most 0.45)
MATCH_TOL = 1e-6  # a decoded y fraction this close to a sent one is that stick


@dataclass
class Sent:
    k: int
    at: float  # perf_counter s
    pending: int | None  # the newest step request's i when it was sent


def main() -> None:
    scale = stick_scale(robot_navigator_params())
    router, port = f"tcp/127.0.0.1:{free_port()}", free_port()
    command = [sys.executable, "-m", "operator_cli.cli", "up", "--no-recorder"]
    command += ["--port", str(port), "--router", router]
    up = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    lock = threading.Lock()
    requests: dict[int, StepRequest] = {}  # newest request per step
    newest_request: list[int] = []
    first_seen: dict[int, float] = {}  # stick k -> perf_counter of its first milestone
    answers: dict[int, list[tuple[str, Pose2, int]]] = {}  # i -> (swing, its landing, stick k)
    sent: list[Sent] = []

    def stick_of(milestone: Milestone) -> int | None:
        request = requests.get(milestone.i)
        if request is None:
            return None
        com = midpoint(request.left, request.right)
        y = relative_pose(milestone.target, com).y / scale.left
        k = round(y / Y_STEP)
        return k if 0 <= k < STICKS and abs(y - k * Y_STEP) < MATCH_TOL else None

    def on_request(_key: str, request: StepRequest) -> None:
        with lock:
            requests[request.i] = request
            newest_request.append(request.i)

    def on_milestone(_key: str, milestone: Milestone) -> None:
        now = time.perf_counter()
        with lock:
            k = stick_of(milestone)
            if k is None:
                return
            first_seen.setdefault(k, now)
            if milestone.swing is not None:
                landing = Pose2(*(milestone.left if milestone.swing == "left" else milestone.right))
                answers.setdefault(milestone.i, []).append((milestone.swing, landing, k))

    try:
        wait_healthy(f"http://127.0.0.1:{port}")
        config = build_zenoh_config(mode="client", connect=[router], multicast_scouting=False)
        with ZenohBus(config) as bus:
            bus.subscribe(STEP_REQUEST_KEY, on_request)
            bus.subscribe(MILESTONE_KEY, on_milestone)
            time.sleep(1.0)  # subscriptions through the router; the robot asks while idle
            next_at = time.perf_counter()
            for k in range(STICKS):
                with lock:
                    pending = newest_request[-1] if newest_request else None
                    sent.append(Sent(k, time.perf_counter(), pending))
                steer = Steer(t=time.time(), x=FORWARD, y=k * Y_STEP, yaw=0.0, source="bench")
                bus.publish(STEER_KEY, steer)
                next_at += PERIOD_S
                time.sleep(max(0.0, next_at - time.perf_counter()))
            bus.publish(STEER_KEY, Steer(t=time.time(), x=0.0, y=0.0, yaw=0.0, source="bench"))
            time.sleep(1.0)
    finally:
        up.send_signal(signal.SIGINT)
        up.wait(timeout=20)
    report(sent, first_seen, requests, answers)
    print(f"  load average during the run: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")


def walked_stick(
    i: int, requests: dict[int, StepRequest], answers: dict[int, list[tuple[str, Pose2, int]]]
) -> int | None:
    """The stick whose answer step i was walked with: the newest whose swing foot landing is
    where the request of step i + 1 says step i's swing foot landed."""
    after = requests.get(i + 1)
    if after is None:
        return None
    for swing, landing, k in reversed(answers.get(i, [])):
        if _same(landing, Pose2(*(after.left if swing == "left" else after.right))):
            return k
    return None


def _same(a: Pose2, b: Pose2) -> bool:
    return math.dist(a[:2], b[:2]) < 1e-6 and abs(a.theta - b.theta) < 1e-6


def report(
    sent: list[Sent],
    first_seen: dict[int, float],
    requests: dict[int, StepRequest],
    answers: dict[int, list[tuple[str, Pose2, int]]],
) -> None:
    latencies = sorted((first_seen[s.k] - s.at) * 1e3 for s in sent if s.k in first_seen)
    if not latencies:
        print("no milestone reflected any stick")
        return
    p99 = latencies[min(len(latencies) - 1, int(0.99 * len(latencies)))]
    seen = f"{len(latencies)}/{len(sent)} sticks seen"
    print(f"Steer on railstep/steer -> first milestone reflecting it ({seen})")
    print(
        f"  p50 {statistics.median(latencies):.1f} ms   p99 {p99:.1f} ms   "
        f"max {latencies[-1]:.1f} ms   (goal p99 <= 20 ms)"
    )
    walked = {i: walked_stick(i, requests, answers) for i in sorted(answers)}
    delays: dict[int, int] = {}
    for s in sent:
        if s.pending is None:
            continue
        later = [i for i, k in walked.items() if i >= s.pending and k is not None and k >= s.k]
        if later:
            delay = min(later) - s.pending
            delays[delay] = delays.get(delay, 0) + 1
    total = sum(delays.values())
    shares = ", ".join(f"{d}: {n} ({100 * n / total:.0f}%)" for d, n in sorted(delays.items()))
    print(f"step a stick change first shapes, after the next one not started: {shares}")
    print(f"  steps walked {sum(k is not None for k in walked.values())} of {len(walked)} answered")


if __name__ == "__main__":
    main()
