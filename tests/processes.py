"""Real railstep processes for the multi-process tests: start, connect a client bus, stop."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path

from schemas import ROBOT_STATE_KEY
from services.common.bus import ZenohBus
from services.common.zenoh_config import build_zenoh_config
from services.supervisor.spare import SPARE_NAME, is_spare
from tests.test_bus import free_tcp_endpoint
from tests.waiting import Inbox, wait_until

WALKING_SERVICES = ("robot", "pattern-generator", "navigator")
"""The services of ``walking_stack`` besides its router, by liveliness name."""


def client_flags(router: str) -> list[str]:
    """The zenoh flags of a service that reaches others only through `router`."""
    return ["--mode", "client", "--connect", router, "--no-multicast-scouting"]


def client_bus(router: str) -> ZenohBus:
    """A test-side bus, a client of `router` with scouting off."""
    return ZenohBus(build_zenoh_config(mode="client", connect=[router], multicast_scouting=False))


def start(module: str, *args: str, wrapper: Sequence[str] = (), **popen) -> subprocess.Popen:
    """`python -m module args...`, optionally behind `wrapper` (e.g. `ip netns exec NS`)."""
    return subprocess.Popen(
        [*wrapper, sys.executable, "-m", module, *args],
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
        **popen,
    )


def stop(processes: Sequence[subprocess.Popen], timeout: float = 15.0) -> None:
    """SIGTERM in reverse start order; SIGKILL what has not stopped within `timeout` s."""
    for process in reversed(processes):
        if process.poll() is None:
            process.send_signal(signal.SIGTERM)
    for process in processes:
        try:
            process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def running_router() -> Iterator[str]:
    """A railstep router on a free loopback endpoint, for a fixture to ``yield from``: yields
    the endpoint, stops the router after."""
    endpoint = free_tcp_endpoint()
    process = start("services.router", "--listen", endpoint, stderr=subprocess.DEVNULL)
    try:
        yield endpoint
    finally:
        stop([process])


def walking_stack(router: str, robot: Sequence[str], **robot_popen) -> list[subprocess.Popen]:
    """Router, robot (its flags, e.g. a netns `wrapper` in robot_popen), pattern generator and
    navigator, each its own process, all clients of `router`."""
    client = client_flags(router)
    return [
        start("services.router", "--listen", router),
        start("services.robot", *robot, *client, **robot_popen),
        start("services.pattern_generator", *client),
        start("services.navigator", *client),
    ]


def stack_robot_states(bus: ZenohBus, patience_s: float) -> Inbox:
    """Wait until ``walking_stack``'s services are alive on ``bus``, then collect every robot
    state in an Inbox."""
    assert bus.wait_for_services(WALKING_SERVICES, patience_s)
    states = Inbox()
    bus.subscribe(ROBOT_STATE_KEY, states)
    return states


def publish_until_walking(bus: ZenohBus, states, target, patience_s: float) -> bool:
    """Re-send `target` until a RobotState in `states` (an Inbox) says the robot walks:
    subscriptions propagate through the router lazily, a first put may find no one."""
    import time

    from schemas import TARGET_KEY

    def walking() -> bool:
        bus.publish(TARGET_KEY, target)
        time.sleep(0.2)
        return any(s.walking for s in states.messages()[-50:])

    return wait_until(walking, patience_s)


def _up_processes(up_pid: int) -> Iterator[tuple[Path, str]]:
    """(/proc entry, stack process name) of every process ``railstep up`` started."""
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            words = [w.decode() for w in (entry / "cmdline").read_bytes().split(b"\0") if w]
        except (OSError, IndexError, ValueError):
            continue
        if ppid != up_pid:
            continue
        if "services.router" in words:
            yield entry, "router"
        elif "operator_cli.cli" in words:  # not an exiting child with no command line left
            yield entry, words[words.index("operator_cli.cli") + 1]


def up_children(up_pid: int) -> dict[str, int]:
    """Stack process name -> pid of every process ``railstep up`` (pid ``up_pid``) started
    and that serves (its warm spares left out), read from /proc (what each child's command
    line runs, whatever ``up`` says)."""
    return {name: int(e.name) for e, name in _up_processes(up_pid) if not is_spare(e.name, name)}


def up_spares(up_pid: int) -> dict[str, int]:
    """Stack process name -> pid of each warm spare of ``railstep up`` (pid ``up_pid``) that
    is imported and waiting (services/supervisor/spare.py)."""
    found = {}
    for entry, name in _up_processes(up_pid):
        try:
            if is_spare(entry.name, name) and (entry / "comm").read_text().strip() == SPARE_NAME:
                found[name] = int(entry.name)
        except OSError:
            continue
    return found


def memory_kib(pid: int) -> tuple[int, int]:
    """(private, shared) resident KiB of a process: RssAnon, and RssShmem (mapped shared memory,
    zenoh's pools, owned by their senders and counted once by the system)."""
    fields = {}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        name, _, value = line.partition(":")
        fields[name] = value
    try:
        return int(fields["RssAnon"].split()[0]), int(fields["RssShmem"].split()[0])
    except KeyError as missing:
        raise AssertionError(f"no {missing} for {pid}") from None
