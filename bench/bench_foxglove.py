"""Foxglove Teleop latency: a Twist sent by a Foxglove WebSocket client -> the Steer it becomes,
heard on zenoh. Real router and bridge processes (`python -m services.foxglove_bridge`), the
protocol client of the tests (tests/foxglove_client.py), 300 distinct Twists at 25 Hz.

Figures printed:
- client send -> Steer received here (p50, p99, max, ms): the bridge's decode and publish plus
  one trip through the router; the bridge's CPU meanwhile (% of one core).
- the bridge's CPU in `railstep up --speed 4 --no-recorder` while the robot walks: with no
  client (it follows no states then), then with a client subscribed to every channel, and
  what that client receives (messages/s per channel, KiB/s).
"""

from __future__ import annotations

import json
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from collections import Counter
from pathlib import Path

from bench.bench_sim_speed import cpu_seconds_by_service
from bench.bench_stack import free_port, wait_healthy
from bench.proc_stats import cpu_seconds
from schemas import STEER_KEY, Steer
from tests import processes
from tests.foxglove_client import FoxgloveClient, twist

TWISTS = 300
PERIOD_S = 0.04  # 25 Hz: Teleop's rate set well above its 1 Hz default
X_STEP = 0.003  # Twist k has linear.x = k * X_STEP (at most 0.9): it names the Steer
WATCH_S = 10.0  # each CPU window of the whole-stack part


def main() -> None:
    teleop_latency()
    bridge_in_the_stack()


def bridge_in_the_stack() -> None:
    router, port, foxglove_port = f"tcp/127.0.0.1:{free_port()}", free_port(), free_port()
    command = [sys.executable, "-m", "operator_cli.cli", "up", "--no-recorder", "--speed", "4"]
    command += ["--port", str(port), "--router", router, "--foxglove-port", str(foxglove_port)]
    up = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        url = f"http://127.0.0.1:{port}"
        wait_healthy(url)
        target = json.dumps({"x": 3.0, "y": 0.0}).encode()  # a walk longer than both windows
        headers = {"content-type": "application/json"}
        urllib.request.urlopen(urllib.request.Request(url + "/target", target, headers))

        def bridge_cpu() -> float:
            return cpu_seconds_by_service(up.pid)["foxglove"]

        time.sleep(2.0)  # walking
        before, started = bridge_cpu(), time.monotonic()
        time.sleep(WATCH_S)
        idle = (bridge_cpu() - before) / (time.monotonic() - started)
        with FoxgloveClient(f"ws://127.0.0.1:{foxglove_port}") as client:
            client.receive_until(lambda: len(client.channels) >= 4)
            client.subscribe(list(client.channels))
            before, started = bridge_cpu(), time.monotonic()
            client.receive_until(lambda: False, timeout=WATCH_S)
            elapsed = time.monotonic() - started
            watched = (bridge_cpu() - before) / elapsed
    finally:
        up.send_signal(signal.SIGINT)
        up.wait(timeout=30)
    rates = Counter(topic for topic, _, _ in client.messages)
    per_s = ", ".join(f"{topic} {n / elapsed:.1f}/s" for topic, n in sorted(rates.items()))
    kib = sum(len(payload) for *_, payload in client.messages) / elapsed / 1024
    print(
        f"bridge in railstep up --speed 4, walking: {100 * idle:.1f}% of a core with no client, "
        f"{100 * watched:.1f}% with one on every channel ({per_s}; {kib:.0f} KiB/s)"
    )


def teleop_latency() -> None:
    router = f"tcp/127.0.0.1:{free_port()}"
    stderr = Path(tempfile.mkdtemp()) / "bridge.err"
    started = [processes.start("services.router", "--listen", router)]
    bridge = processes.start(
        "services.foxglove_bridge",
        *("--port", "0", *processes.client_flags(router), "--insecure"),  # an open router
        stderr=stderr.open("w"),
    )
    started.append(bridge)
    bus = processes.client_bus(router)
    heard: dict[int, float] = {}  # twist k -> perf_counter of its first Steer
    changed = threading.Condition()

    def on_steer(_key: str, steer: Steer) -> None:
        k = round(steer.x / X_STEP)
        with changed:
            heard.setdefault(k, time.perf_counter())
            changed.notify_all()

    try:
        assert bus.wait_for_services(["foxglove"], 60), stderr.read_text()
        url = re.search(r"serving Foxglove on (ws://\S+)", stderr.read_text()).group(1)
        subscription = bus.subscribe(STEER_KEY, on_steer)
        with FoxgloveClient(url) as client:
            client.advertise(1, "/cmd_vel", "geometry_msgs/Twist")
            with changed:  # warm-up: the subscription reaches the bridge through the router
                while 0 not in heard:
                    client.publish(1, twist())
                    changed.wait(0.1)
            cpu_before, wall_before = cpu_seconds(bridge.pid), time.monotonic()
            sent: dict[int, float] = {}
            for k in range(1, TWISTS + 1):
                sent[k] = time.perf_counter()
                client.publish(1, twist(x=k * X_STEP))
                time.sleep(PERIOD_S)
            with changed:
                changed.wait_for(lambda: all(k in heard for k in sent), timeout=5.0)
            cpu = (cpu_seconds(bridge.pid) - cpu_before) / (time.monotonic() - wall_before)
            client.publish(1, twist())
        subscription.close()
    finally:
        bus.close()
        processes.stop(started)
    latencies = sorted(1000 * (heard[k] - at) for k, at in sent.items() if k in heard)
    lost = len(sent) - len(latencies)
    p99 = latencies[min(len(latencies) - 1, round(0.99 * (len(latencies) - 1)))]
    print(
        f"Twist -> Steer on zenoh ({len(latencies)} of {len(sent)}, {lost} lost): "
        f"p50 {statistics.median(latencies):.2f} ms, p99 {p99:.2f} ms, "
        f"max {latencies[-1]:.2f} ms; bridge CPU {100 * cpu:.1f}% of a core at 25 Hz"
    )


if __name__ == "__main__":
    main()
