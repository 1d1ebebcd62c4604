"""SignalRelay: a signal's call runs off the main thread, so it may take a lock the main thread
holds when the signal comes (what Event.set does to a main thread inside Event.wait: a router
stopped by SIGTERM hung there for good)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

from services.common.signal_relay import SignalRelay


def test_a_signal_while_the_main_thread_holds_the_lock_its_call_needs_does_not_deadlock():
    held = threading.Lock()
    called: list[tuple[int, bool]] = []
    done = threading.Event()

    def on_signal(signum: int) -> None:
        with held:  # the main thread has it when the signal comes
            called.append((signum, threading.current_thread() is threading.main_thread()))
        done.set()

    before = signal.getsignal(signal.SIGTERM)
    relay = SignalRelay(on_signal)
    relay.install()
    try:
        with held:
            signal.raise_signal(signal.SIGTERM)  # the handler runs here, on this thread
            time.sleep(0.05)  # a handler making the call itself would never get past this
        assert done.wait(5.0)
    finally:
        relay.restore()
    assert called == [(signal.SIGTERM, False)]
    assert signal.getsignal(signal.SIGTERM) is before  # put back


def test_the_router_stops_on_sigterm_every_time_however_the_signal_falls():
    """The router's main thread waits on an Event in 0.1 s turns; SIGTERM at random moments
    of it, 20 routers: each exits 0 within 10 s (before the relay one in ~30 hung)."""
    from tests.processes import free_tcp_endpoint

    for k in range(20):
        router = subprocess.Popen(
            [sys.executable, "-m", "services.router", "--listen", free_tcp_endpoint()],
            stderr=subprocess.PIPE,
            text=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
        try:
            assert router.stderr is not None
            line = router.stderr.readline()  # its handlers are in place once it routes
            assert "routing on" in line, line
            time.sleep(0.0137 * k)  # at a different phase of each 0.1 s turn
            router.send_signal(signal.SIGTERM)
            _, err = router.communicate(timeout=10)
        finally:
            if router.poll() is None:
                router.kill()
                router.communicate()
        assert router.returncode == 0, err
