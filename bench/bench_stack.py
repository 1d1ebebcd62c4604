"""Latency from `POST /target` to the first `railstep/milestone` that reflects it, through a
real `railstep up` (router, robot at 1x, pattern generator, navigator, api; no recorder)."""

from __future__ import annotations

import json
import signal
import socket
import statistics
import subprocess
import sys
import threading
import time
import urllib.request

from schemas import MILESTONE_KEY
from services.common.bus import ZenohBus
from services.common.zenoh_config import build_zenoh_config

SAMPLES = 30


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def post(url: str, payload: dict) -> None:
    request = urllib.request.Request(
        url,
        json.dumps(payload).encode(),
        method="POST",
        headers={"content-type": "application/json"},
    )
    urllib.request.urlopen(request, timeout=5).read()


def wait_healthy(url: str, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            if urllib.request.urlopen(url + "/health", timeout=1).status == 200:
                return
        except OSError:
            time.sleep(0.2)
    raise RuntimeError("the stack did not become healthy")


def main() -> None:
    router, port = f"tcp/127.0.0.1:{free_port()}", free_port()
    up = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "operator_cli.cli",
            "up",
            "--no-recorder",
            "--port",
            str(port),
            "--router",
            router,
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    url = f"http://127.0.0.1:{port}"
    arrived: dict[tuple[float, float], float] = {}
    seen = threading.Condition()

    def on_milestone(_key, milestone) -> None:
        with seen:
            arrived.setdefault(
                (round(milestone.target[0], 6), round(milestone.target[1], 6)), time.perf_counter()
            )
            seen.notify_all()

    try:
        wait_healthy(url)
        bus = ZenohBus(
            build_zenoh_config(mode="client", connect=[router], multicast_scouting=False)
        )
        with bus:
            bus.subscribe(MILESTONE_KEY, on_milestone)
            latencies = []
            for k in range(SAMPLES):
                target = (round(0.05 * (k % 2), 6), round(0.001 * (k + 1), 6))  # all distinct
                sent = time.perf_counter()
                post(url + "/target", {"x": target[0], "y": target[1], "theta": 0.0})
                with seen:
                    seen.wait_for(lambda t=target: t in arrived, timeout=5.0)
                if target in arrived:
                    latencies.append((arrived[target] - sent) * 1e3)
                time.sleep(0.3)
    finally:
        up.send_signal(signal.SIGINT)
        up.wait(timeout=20)
    latencies.sort()
    print(f"POST /target -> first milestone with that target ({len(latencies)}/{SAMPLES} seen)")
    print(
        f"  median {statistics.median(latencies):.1f} ms   "
        f"p99 {latencies[min(len(latencies) - 1, int(0.99 * len(latencies)))]:.1f} ms"
    )


if __name__ == "__main__":
    main()
