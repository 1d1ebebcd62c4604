"""Bus and recording figures: one zenoh hop between two processes, MCAP write throughput.

Run from the repository root: ``.venv/bin/python -m bench.bench_bus`` (``--help`` for sizes).
Latency is one-way: the sender stamps each message with CLOCK_MONOTONIC, which Linux shares
between processes, and the receiver subtracts it from its own reading on arrival. Messages
are paced (not flooded) so the figure is a hop, not a queue.
"""

import argparse
import os
import signal
import socket
import statistics
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from schemas import JOINT_COMMAND_KEY, ROBOT_STATE_KEY, Contacts, JointCommand, RobotState
from services.common.bus import ZenohBus
from services.common.mcap_log import McapLogWriter, read_recording
from services.common.zenoh_config import build_zenoh_config, start_router

REPO = Path(__file__).resolve().parents[1]
PREFIX = "bench"  # keeps bench traffic away from a live railstep on the same machine
RAW_KEY = "bench/raw"
NAMES = tuple(f"joint_{index}" for index in range(12))
RECEIVER = "bench-receiver"


def free_endpoint() -> str:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{probe.getsockname()[1]}"


def joint_command(seq: int) -> JointCommand:
    return JointCommand(t=time.monotonic(), names=NAMES, positions=[0.1] * 12, seq=seq)


def run_sender(endpoint: str, count: int, rate_hz: float) -> None:
    """The child process: wait for the receiver, then send ``count`` paced messages through
    the Bus (JSON + validation), each followed half a period later by raw zenoh bytes."""
    config = build_zenoh_config(mode="client", connect=[endpoint], multicast_scouting=False)
    with ZenohBus(config, prefix=PREFIX) as bus:
        if not bus.wait_for_services([RECEIVER], timeout_s=30):
            raise SystemExit("receiver never showed up")
        time.sleep(0.5)  # let the receiver's subscriptions reach us
        period = 1.0 / rate_hz
        raw = bus.session.declare_publisher(RAW_KEY, express=True)
        # Interleaved, so both paths see the same machine load.
        for seq in range(count):
            bus.publish(JOINT_COMMAND_KEY, joint_command(seq))
            time.sleep(period / 2)
            raw.put(struct.pack("<q", time.monotonic_ns()))
            time.sleep(period / 2)
        raw.undeclare()
        time.sleep(0.5)  # let the last samples leave before the session closes


def percentiles_us(samples_ns: list[int]) -> dict[str, float | int]:
    ordered = sorted(samples_ns)

    def at(fraction: float) -> float:
        return ordered[min(len(ordered) - 1, int(fraction * len(ordered)))] / 1000

    return {
        "p50": at(0.50),
        "p90": at(0.90),
        "p99": at(0.99),
        "max": ordered[-1] / 1000,
        "mean": statistics.fmean(ordered) / 1000,
    }


def measure_hop(count: int, rate_hz: float, warmup: int) -> dict[str, dict[str, float | int]]:
    """Latency figures (µs) of one hop, receiver here, sender in a child process."""
    endpoint = free_endpoint()
    bus_latency: list[int] = []
    raw_latency: list[int] = []
    done = threading.Event()

    def on_command(_key: str, message: JointCommand) -> None:
        bus_latency.append(time.monotonic_ns() - round(message.t * 1e9))

    def on_raw(sample) -> None:
        (sent,) = struct.unpack("<q", sample.payload.to_bytes())
        raw_latency.append(time.monotonic_ns() - sent)
        if len(raw_latency) >= count:
            done.set()

    config = build_zenoh_config(mode="peer", listen=[endpoint], multicast_scouting=False)
    with ZenohBus(config, prefix=PREFIX) as bus:
        bus.subscribe(JOINT_COMMAND_KEY, on_command)
        raw_subscriber = bus.session.declare_subscriber(RAW_KEY, on_raw)
        bus.declare_liveliness(RECEIVER)
        sender = subprocess.Popen(
            [sys.executable, "-m", "bench.bench_bus", "--role", "sender", "--endpoint", endpoint]
            + ["--count", str(count), "--rate", str(rate_hz)],
            cwd=REPO,
            env=os.environ | {"PYTHONPATH": str(REPO)},
        )
        done.wait(timeout=60 + 2 * count / rate_hz)
        sender.wait(timeout=60)
        raw_subscriber.undeclare()
    return {
        "bus (JSON+validation)": percentiles_us(bus_latency[warmup:]) | {"n": len(bus_latency)},
        "raw zenoh bytes": percentiles_us(raw_latency[warmup:]) | {"n": len(raw_latency)},
    }


def run_token_holder(endpoint: str) -> None:
    """The child process of the liveliness figure: declare a token, say when, wait to die."""
    config = build_zenoh_config(mode="client", connect=[endpoint], multicast_scouting=False)
    with ZenohBus(config, prefix=PREFIX) as bus:
        bus.declare_liveliness("bench-token")
        print(time.monotonic_ns(), flush=True)
        time.sleep(120)


def measure_liveliness(rounds: int) -> dict[str, dict[str, float | int]]:
    """How long (ms) a watcher takes to see a service's token appear, and vanish on kill -9,
    through a router, as ``railstep up`` runs it."""
    endpoint = free_endpoint()
    appeared: list[int] = []
    vanished: list[int] = []
    events: dict[bool, int] = {}
    changed = threading.Condition()

    def on_change(service: str, alive: bool) -> None:
        with changed:
            events[alive] = time.monotonic_ns()
            changed.notify_all()

    config = build_zenoh_config(mode="client", connect=[endpoint], multicast_scouting=False)
    with start_router(endpoint), ZenohBus(config, prefix=PREFIX) as watcher:
        watcher.watch_liveliness(on_change)
        for _ in range(rounds):
            events.clear()
            holder = subprocess.Popen(
                [sys.executable, "-m", "bench.bench_bus", "--role", "token", "--endpoint"]
                + [endpoint],
                cwd=REPO,
                env=os.environ | {"PYTHONPATH": str(REPO)},
                stdout=subprocess.PIPE,
                text=True,
            )
            assert holder.stdout is not None
            declared = int(holder.stdout.readline())
            with changed:
                changed.wait_for(lambda: True in events, timeout=30)
            appeared.append(events[True] - declared)
            killed = time.monotonic_ns()
            holder.send_signal(signal.SIGKILL)
            holder.wait()
            with changed:
                changed.wait_for(lambda: False in events, timeout=30)
            vanished.append(events[False] - killed)

    def ms(samples: list[int]) -> dict[str, float | int]:
        return {
            "median": statistics.median(samples) / 1e6,
            "max": max(samples) / 1e6,
            "n": len(samples),
        }

    return {"token appears": ms(appeared), "gone after kill -9": ms(vanished)}


def robot_state(step: int) -> RobotState:
    return RobotState(
        t=step * 0.01,
        base=(0.01 * step, 0.0, 0.8, 0.0, 0.01, 0.001 * step),
        left_foot=(0.01 * step, 0.1, 0.0, 0.0),
        right_foot=(0.01 * step, -0.1, 0.0, 0.0),
        contacts=Contacts(left=True, right=step % 2 == 0),
        cop=(0.01, 0.02),
        fallen=False,
        step=step,
    )


def measure_mcap(count: int) -> dict[str, dict[str, float]]:
    """Write throughput of ``count`` RobotStates per compression, and read-back speed."""
    messages = [robot_state(step) for step in range(count)]
    figures = {}
    with tempfile.TemporaryDirectory() as directory:
        for compression in ("zstd", "lz4", "none"):
            path = Path(directory) / f"bench-{compression}.mcap"
            start = time.perf_counter()
            with McapLogWriter(path, compression=compression) as writer:
                for message in messages:
                    writer.write(ROBOT_STATE_KEY, message)
            written = time.perf_counter() - start
            start = time.perf_counter()
            read = len(read_recording(path))
            reread = time.perf_counter() - start
            assert read == count
            figures[compression] = {
                "write msg/s": count / written,
                "write us/msg": written / count * 1e6,
                "read msg/s": read / reread,
                "file bytes/msg": path.stat().st_size / count,
            }
    return figures


def print_table(title: str, rows: dict[str, dict[str, float | int]]) -> None:
    print(title)
    for name, values in rows.items():
        cells = "  ".join(
            f"{key}={value:,}" if isinstance(value, int) else f"{key}={value:,.1f}"
            for key, value in values.items()
        )
        print(f"  {name:24s} {cells}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--role", choices=("bench", "sender", "token"), default="bench")
    parser.add_argument("--endpoint", help="sender only: the receiver's endpoint")
    parser.add_argument("--count", type=int, default=3000, help="messages per latency phase")
    parser.add_argument("--rate", type=float, default=500.0, help="send rate, Hz")
    parser.add_argument("--warmup", type=int, default=200, help="first messages not counted")
    parser.add_argument("--mcap-count", type=int, default=20000)
    parser.add_argument("--liveliness-rounds", type=int, default=5)
    args = parser.parse_args(argv)
    if args.role == "sender":
        run_sender(args.endpoint, args.count, args.rate)
        return 0
    if args.role == "token":
        run_token_holder(args.endpoint)
        return 0
    print(f"one zenoh hop between two processes, {args.count} messages at {args.rate:g} Hz (µs)")
    print_table("latency", measure_hop(args.count, args.rate, args.warmup))
    print(f"liveliness through a router, {args.liveliness_rounds} rounds (ms)")
    print_table("liveliness", measure_liveliness(args.liveliness_rounds))
    print(f"MCAP, {args.mcap_count} RobotState messages")
    print_table("recording", measure_mcap(args.mcap_count))
    return 0


if __name__ == "__main__":
    sys.exit(main())
