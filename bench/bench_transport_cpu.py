"""What one zenoh sample costs in CPU on this machine, sent and received between two processes.

A publisher (this process) puts 600-byte samples at ~1000/s, the rate of a 5x stack's robot
state, to a subscriber process; both CPU times are read from /proc over the same seconds.
Subscriber handlers, one run each:

- ``python callback``: zenoh-python's default, a Python function per sample;
- ``rust only``: a one-slot ring that Python empties only every 20 ms, so nearly every sample
  ends in zenoh's Rust receive path: the cost below any Python code;
- ``no subscriber``: the session connected, nothing subscribed (the idle floor).

Every railstep message is such a sample, so this bounds what any stack of these processes can
cost per 5 ms tick, whatever the Python above it does.
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time

import zenoh

from bench.bench_bus import free_endpoint
from bench.bench_subscriber_backlog import session
from bench.proc_stats import cpu_seconds

SECONDS = 8.0
PAYLOAD = b"x" * 600
KEY = "bench/transport"
HANDLERS = ("python callback", "rust only", "no subscriber")


def subscriber(endpoint: str, handler: str) -> None:
    """The subscriber process: runs until its standard input closes."""
    with session("connect/endpoints", endpoint) as s:
        if handler == "python callback":
            s.declare_subscriber(KEY, lambda sample: sample.payload.to_bytes())
        elif handler == "rust only":
            subscription = s.declare_subscriber(KEY, zenoh.handlers.RingChannel(1))
            ring = subscription.handler  # the subscription is kept: dropped, it would undeclare

            def rarely() -> None:
                try:
                    while ring.recv() is not None:
                        time.sleep(0.02)
                except zenoh.ZError:  # the session closed
                    return

            threading.Thread(target=rarely, daemon=True).start()
        print("ready", flush=True)
        sys.stdin.read()


def measure(publisher: zenoh.Publisher, endpoint: str, handler: str) -> tuple[float, float]:
    """(subscriber, publisher) CPU in microseconds per sample."""
    child = subprocess.Popen(
        [sys.executable, "-m", "bench.bench_transport_cpu", "--subscriber", endpoint, handler],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        child.stdout.readline()
        time.sleep(1.5)  # the subscription reaches the publisher
        sub0, pub0, start, sent = cpu_seconds(child.pid), cpu_seconds(), time.monotonic(), 0
        while time.monotonic() - start < SECONDS:
            publisher.put(PAYLOAD)
            sent += 1
            time.sleep(0.001)
        sub1, pub1 = cpu_seconds(child.pid), cpu_seconds()
    finally:
        child.stdin.close()
        child.wait(timeout=20)
    return (sub1 - sub0) / sent * 1e6, (pub1 - pub0) / sent * 1e6


def main() -> None:
    if len(sys.argv) == 4 and sys.argv[1] == "--subscriber":
        subscriber(sys.argv[2], sys.argv[3])
        return
    endpoint = free_endpoint()
    print(f"CPU per 600-byte sample at ~1000 samples/s, {SECONDS:.0f} s per handler")
    with session("listen/endpoints", endpoint) as s:
        publisher = s.declare_publisher(KEY, express=True)
        for handler in HANDLERS:
            received, sent = measure(publisher, endpoint, handler)
            print(f"  {handler:16s} subscriber {received:5.0f} us   publisher {sent:5.0f} us")


if __name__ == "__main__":
    main()
