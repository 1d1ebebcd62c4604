"""A service still running STOP_DUMP_S after SIGTERM dumps every thread's stack to its log
(stderr): a hang at shutdown then says where it waits. One that stops in time dumps nothing."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time

CHILD = textwrap.dedent(
    """
    import argparse, sys, time
    import services.common.process as process
    from services.common.bus import InMemoryBus

    process.STOP_DUMP_S = 0.5
    with process.ServiceProcess("probe", argparse.Namespace(), InMemoryBus()) as proc:
        print("up", flush=True)
        while proc.running or sys.argv[1] == "stuck":
            time.sleep(0.02)
    time.sleep(1.5)  # past STOP_DUMP_S: a dump not cancelled at exit would come now
    """
)


def run_child(mode: str) -> str:
    """Start the probe service (``stuck``: it ignores the stop), SIGTERM it once up; its
    stderr after 2.5 s."""
    child = subprocess.Popen([sys.executable, "-c", CHILD, mode], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        assert child.stdout is not None and child.stdout.readline().strip() == "up"
        child.send_signal(signal.SIGTERM)
        time.sleep(2.5)
    finally:
        child.kill()
        _, err = child.communicate(timeout=10)
    return err


def test_a_service_stuck_after_sigterm_dumps_its_threads_stacks() -> None:
    err = run_child("stuck")
    assert "most recent call first" in err, err
    assert "time.sleep" in err or "<string>" in err, err


def test_a_service_that_stops_in_time_dumps_nothing() -> None:
    err = run_child("stops")
    assert "SIGTERM: stopping" in err and "stopped" in err, err
    assert "most recent call first" not in err, err
