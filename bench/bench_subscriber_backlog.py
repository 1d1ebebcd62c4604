"""What a subscriber slower than its publisher costs in memory, by zenoh-python handler.

A callable given to ``declare_subscriber`` runs "indirect" (zenoh-python's default): each
sample is queued for a Python thread, with no bound. A callback that cannot keep up, as on a
machine with every core busy, then grows the process without limit. ``Callback(...,
indirect=False)`` runs it on zenoh's network thread: the backlog stays in the transport,
where congestion control drops it. Each run here: 2 KB samples at ~2000/s for SECONDS, a
callback taking 2 ms (500/s), the two sessions in one process, peer to peer on loopback.
"""

from __future__ import annotations

import time

import zenoh

from bench.bench_bus import free_endpoint
from bench.proc_stats import rss_mib

SECONDS = 15.0
PAYLOAD = b"x" * 2000
CALLBACK_S = 0.002


def session(role: str, endpoint: str) -> zenoh.Session:
    config = zenoh.Config()
    config.insert_json5(role, f'["{endpoint}"]')
    config.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(config)


def run(indirect: bool) -> tuple[int, int, float]:
    """(samples sent, samples handled, RSS growth in MiB)."""
    endpoint = free_endpoint()
    handled = [0]

    def slow(_sample: zenoh.Sample) -> None:
        handled[0] += 1
        time.sleep(CALLBACK_S)

    with (
        session("listen/endpoints", endpoint) as publisher_session,
        session("connect/endpoints", endpoint) as subscriber_session,
    ):
        subscriber_session.declare_subscriber(
            "bench/backlog", zenoh.handlers.Callback(slow, indirect=indirect)
        )
        time.sleep(1.0)
        publisher = publisher_session.declare_publisher("bench/backlog")
        before, sent, start = rss_mib(), 0, time.monotonic()
        while time.monotonic() - start < SECONDS:
            publisher.put(PAYLOAD)
            sent += 1
            time.sleep(0.0005)
        grown = rss_mib() - before
        return sent, handled[0], grown


def main() -> None:
    print(f"a {CALLBACK_S * 1e3:.0f} ms callback against ~2000 samples/s for {SECONDS:.0f} s")
    for indirect in (True, False):
        sent, handled, grown = run(indirect)
        name = "indirect (default)" if indirect else "indirect=False   "
        print(f"  {name}: sent {sent}, handled {handled}, RSS +{grown:.1f} MiB")


if __name__ == "__main__":
    main()
