"""A connection flood past the api's file limit: a real ``railstep api`` process and two
flooding processes, one holding its connections half-open, the other having sent each an
unfinished request line (a slowloris). In the slow suite (`make soak`) they hold 10,500 each
(21,000, over the 20,000 open files the api may have); in the normal suite 1,000 each against
an api allowed 1,024 files. While it lasts the api refuses cheaply (it holds at most its cap,
as bare sockets: no HTTP protocol is built for a connection before its request head is in);
once it ends /stop answers, the api's memory is back within 10 % and its log has grown by a
few lines, not a traceback per accept."""

import resource
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from tests.processes import start, stop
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
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise AssertionError(f"no VmRSS for {pid}")


def limit_files(count: int | None):
    """A preexec_fn giving the child at most ``count`` open files (None: no change)."""
    if count is None:
        return None
    return lambda: resource.setrlimit(resource.RLIMIT_NOFILE, (count, count))


@pytest.mark.parametrize(
    ("connections_each", "file_limit"),
    [pytest.param(1_000, 1_024, id="2000-over-1024-files"),
     pytest.param(10_500, None, id="21000-over-20000-files", marks=pytest.mark.slow)],
)  # fmt: skip
def test_a_flood_past_the_file_limit_is_refused_cheaply_and_leaves_nothing_behind(
    tmp_path, connections_each, file_limit
):
    port, router = free_port(), free_tcp_endpoint()
    log_path = tmp_path / "api.log"
    log = log_path.open("wb")
    api = start(
        "services.api", "--port", str(port), "--expect", "api", "--mode", "peer",
        "--listen", router, "--no-multicast-scouting", stdout=log, stderr=subprocess.STDOUT,
        preexec_fn=limit_files(file_limit),
    )  # fmt: skip
    flooders: list[subprocess.Popen] = []
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=5.0) as client:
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
            for sent in FLOODS
        ]
        peak_mib, during = before_mib, []
        while any(f.poll() is None for f in flooders):
            peak_mib = max(peak_mib, rss_mib(api.pid))
            try:
                during.append(timed_stop(f"http://127.0.0.1:{port}"))
            except OSError as error:
                during.append((0, float("nan")))
                print(f"stop during the flood: {error}")
            time.sleep(0.5)
        reports = [f.communicate(timeout=PATIENCE_S)[0].strip() for f in flooders]
        ended = time.monotonic()
        status, after_flood_s = timed_stop(f"http://127.0.0.1:{port}")
        since_end = time.monotonic() - ended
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
    text = log_path.read_text(errors="replace")
    tracebacks = text.count("Traceback")
    served = [s for s, _ in during if s == 202]
    print(
        f"flood of {len(FLOODS)} x {connections_each}: {reports}; api RSS {before_mib:.0f} MiB "
        f"before, {peak_mib:.0f} peak, {after_mib:.0f} after ({after_mib / before_mib - 1:+.0%}); "
        f"stops during the flood {len(served)}/{len(during)} answered "
        f"(max {max((t for s, t in during if s == 202), default=float('nan')) * 1000:.0f} ms); "
        f"/stop after it: {status} in {after_flood_s * 1000:.0f} ms ({since_end:.2f} s after "
        f"the end); log +{log_growth} bytes, {tracebacks} tracebacks"
    )
    assert status == 202
    assert tracebacks == 0, text[-3000:]
    assert log_growth < 10_000, text[-3000:]
    assert after_mib <= before_mib * MEMORY_RATIO, (before_mib, after_mib)
