"""Robot states the recorder missed on ``railstep up``, secured (user/password and the ACL,
the default) against ``--insecure``, in one run (the load average printed with it).

Each run starts the stack, walks the robot to a target and back for ``--seconds`` of wall
time, stops it with Ctrl-C, and counts the recorded robot states against the robot's own
tick count (its exit line), as ``tests/test_stack_e2e.py`` checks every tick recorded, and
times the stop (``railstep up`` kills a service that has not exited 1 s after its SIGTERM).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from tests.test_stack_e2e import Stack, tick_figures

WALK_M = 1.0


def recorded_states(log_dir: Path) -> list[float]:
    """The robot clock (s) of every robot state in the one MCAP under ``log_dir``."""
    from mcap.reader import make_reader

    [path] = sorted(log_dir.glob("*.mcap"))
    with path.open("rb") as stream:
        return [
            json.loads(message.data)["t"]
            for _schema, _channel, message in make_reader(stream).iter_messages(
                topics=["railstep/robot/state"]
            )
        ]


def run_once(tmp: Path, insecure: bool, seconds: float) -> str:
    """One stack walking ``seconds`` of wall time; a line of figures."""
    stack = Stack(tmp, insecure=insecure)
    try:
        stack.wait_healthy()
        deadline, sign = time.monotonic() + seconds, 1.0
        while time.monotonic() < deadline:
            stack.post("/target", {"x": sign * WALK_M, "y": 0.0, "theta": 0.0})
            sign = -sign
            time.sleep(min(5.0, max(0.0, deadline - time.monotonic())))
    finally:
        stop_s = stack.stop()
    killed = (tmp / "up.err").read_text().count("did not stop within")
    recorded, expected, last, ticks = tick_figures(
        recorded_states(stack.log_dir), stack.process.stdout.read()
    )
    return (
        f"{recorded} of {expected} robot states recorded ({expected - recorded} missed); "
        f"last recorded tick {last} of the robot's {ticks}; Ctrl-C to exit {stop_s:.2f} s, "
        f"{killed} services killed for not exiting"
    )


def main(argv: list[str] | None = None) -> None:
    """Secured, then insecure, then both again; print each run's figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=30.0, help="wall s of walking per run")
    parser.add_argument("--rounds", type=int, default=1)
    args = parser.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.1f}")
    for _ in range(args.rounds):
        for insecure in (False, True):
            with tempfile.TemporaryDirectory() as tmp:
                line = run_once(Path(tmp), insecure, args.seconds)
            name = "--insecure" if insecure else "secured"
            print(f"  {name:10} {line} (load {os.getloadavg()[0]:.1f})", flush=True)


if __name__ == "__main__":
    main()
