"""A connection flood past the api's file limit: a real ``railstep api`` process and two
flooding processes, one holding its connections half-open, the other having sent each an
unfinished request line (a slowloris). In the slow suite (`make soak`) they hold 10,500 each
(21,000, over the 20,000 open files the api may have); in the normal suite 1,000 each against
an api allowed 1,024 files. While it lasts the api refuses cheaply (it holds at most its cap,
as bare sockets: no HTTP protocol is built for a connection before its request head is in);
once it ends /stop answers, the api's memory is back within 10 % and its log has grown by a
few lines, not a traceback per accept."""

import os
import resource
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest

from tests.processes import stop
from tests.test_api_zenoh import answers, free_port
from tests.test_bus import free_tcp_endpoint, wait_until
from tests.test_security_http import timed_stop

pytestmark = pytest.mark.timeout(600)

HOLD_S = 8.0
PATIENCE_S = 60.0
# What each flooding process sends on each of its connections: nothing (half-open), and the
# start of a request line (a slowloris).
FLOODS = ("", "GET /state HTTP/1.1")
# The figure: the api's resident memory after the flood, over before it.
MEMORY_RATIO = 1.10

# One flooding process: opens its connections as fast as it can, sends each what it is told,
# holds them HOLD_S, prints how many were accepted, closes them all.
FLOOD = """
import resource, socket, sys, time
soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
resource.setrlimit(resource.RLIMIT_NOFILE, (hard, hard))
port, count, hold_s = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
sent = sys.argv[4].encode()
socks, failed = [], 0
for _ in range(count):
    sock = socket.socket()
    sock.settimeout(2.0)
    try:
        sock.connect(("127.0.0.1", port))
        if sent:
            sock.sendall(sent)
        socks.append(sock)
    except OSError:
        failed += 1
        sock.close()
print(f"opened {len(socks)} failed {failed}", flush=True)
time.sleep(hold_s)
for sock in socks:
    sock.close()
"""


def rss_mib(pid: int) -> float:
    """Resident memory of process ``pid``, MiB."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise AssertionError(f"no VmRSS for {pid}")


def limit_files(count: int | None):
    """A preexec_fn giving the child at most ``count`` open files (None: no change)."""
    if count is None:
        return None
    return lambda: resource.setrlimit(resource.RLIMIT_NOFILE, (count, count))


@dataclass
class Flood:
    """What one flood of an api did: RSS (MiB) before, at its peak and HOLD_S after it;
    (status, s) of each /stop during it and of the first after it; the log's growth."""

    reports: list[str]
    before_mib: float
    peak_mib: float
    after_mib: float
    during: list[tuple[int, float]]
    stop_after: tuple[int, float]
    since_end_s: float
    log_growth: int
    log: str

    @property
    def tracebacks(self) -> int:
        """Tracebacks in the api's whole log."""
        return self.log.count("Traceback")

    def summary(self) -> str:
        """One line of figures."""
        served = [t for s, t in self.during if s == 202]
        status, after_s = self.stop_after
        return (
            f"{self.reports}; api RSS {self.before_mib:.0f} MiB before, {self.peak_mib:.0f} "
            f"peak, {self.after_mib:.0f} after ({self.after_mib / self.before_mib - 1:+.0%}); "
            f"stops during the flood {len(served)}/{len(self.during)} answered "
            f"(max {max(served, default=float('nan')) * 1000:.0f} ms); /stop after it: "
            f"{status} in {after_s * 1000:.0f} ms ({self.since_end_s:.2f} s after the end); "
            f"log +{self.log_growth} bytes, {self.tracebacks} tracebacks"
        )


def flood_api(
    log_path: Path,
    connections_each: int,
    floods: Sequence[str] = FLOODS,
    file_limit: int | None = None,
    env: Mapping[str, str] | None = None,
) -> Flood:
    """Start a ``railstep api`` (its environment plus ``env``, at most ``file_limit`` open
    files) logging to ``log_path``, flood it with one process per entry of ``floods``
    (what each sends on each of its ``connections_each`` connections), and measure."""
    port, router = free_port(), free_tcp_endpoint()
    url = f"http://127.0.0.1:{port}"
    log = log_path.open("wb")
    api = subprocess.Popen(
        [sys.executable, "-m", "services.api", "--port", str(port), "--expect", "api",
         "--mode", "peer", "--listen", router, "--no-multicast-scouting"],
        env={**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})},
        stdout=log, stderr=subprocess.STDOUT, preexec_fn=limit_files(file_limit),
    )  # fmt: skip
    flooders: list[subprocess.Popen] = []
    try:
        with httpx.Client(base_url=url, timeout=5.0) as client:
            assert wait_until(lambda: answers(client) or api.poll() is not None, PATIENCE_S)
            for _ in range(20):  # warm: the code paths a stop takes are loaded
                client.post("/stop")
        time.sleep(1.0)
        before_mib, log_before = rss_mib(api.pid), log_path.stat().st_size
        flooders = [
            subprocess.Popen(
                [sys.executable, "-c", FLOOD, str(port), str(connections_each), str(HOLD_S), sent],
                stdout=subprocess.PIPE,
                text=True,
            )  # fmt: skip
            for sent in floods
        ]
        peak_mib, during = before_mib, []
        while any(f.poll() is None for f in flooders):
            peak_mib = max(peak_mib, rss_mib(api.pid))
            try:
                during.append(timed_stop(url))
            except OSError as error:
                during.append((0, float("nan")))
                print(f"stop during the flood: {error}")
            time.sleep(0.5)
        reports = [f.communicate(timeout=PATIENCE_S)[0].strip() for f in flooders]
        ended = time.monotonic()
        stop_after = timed_stop(url)
        since_end_s = time.monotonic() - ended
        time.sleep(HOLD_S)  # the held connections' timeouts run out, then memory is measured
        after_mib = rss_mib(api.pid)
        log_growth = log_path.stat().st_size - log_before
        assert api.poll() is None, "the api died under the flood"
    finally:
        for flooder in flooders:
            if flooder.poll() is None:
                flooder.kill()
                flooder.wait()
        stop([api])
        log.close()
    return Flood(
        reports, before_mib, peak_mib, after_mib, during, stop_after, since_end_s, log_growth,
        log_path.read_text(errors="replace"),
    )  # fmt: skip


@pytest.mark.parametrize(
    ("connections_each", "file_limit"),
    [pytest.param(600, 512, id="1200-over-512-files"),
     pytest.param(10_500, None, id="21000-over-20000-files", marks=pytest.mark.slow)],
)  # fmt: skip
def test_a_flood_past_the_file_limit_is_refused_cheaply_and_leaves_nothing_behind(
    tmp_path, connections_each, file_limit
):
    flood = flood_api(tmp_path / "api.log", connections_each, file_limit=file_limit)
    print(f"flood of {len(FLOODS)} x {connections_each}: {flood.summary()}")
    assert flood.stop_after[0] == 202
    assert flood.tracebacks == 0, flood.log[-3000:]
    assert flood.log_growth < 10_000, flood.log[-3000:]
    assert flood.after_mib <= flood.before_mib * MEMORY_RATIO, (flood.before_mib, flood.after_mib)
