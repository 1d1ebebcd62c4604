"""Warm spares: a service's successor, started and imported before the service dies.

A killed service's restart used to spend most of its time in the interpreter starting and
importing (0.5-1.0 s of CPU per service: zenoh, numpy, PyBullet, FastAPI), which a loaded
machine stretches to seconds. So `railstep up` keeps one spare per service: the same command
line, started with ``$RAILSTEP_SPARE`` set, which imports everything, parses its arguments and
then waits on its standard input (`wait_if_spare`). When the service dies, the supervisor
writes `GO` there and the spare runs as the service; a new spare is started later. A spare
whose standard input closes (the stack stops) exits 0 having done nothing.

A spare has ``$RAILSTEP_SPARE`` in its ``/proc/PID/environ`` for good, and is named
`SPARE_NAME` in ``/proc/PID/comm`` (what ``ps``/``top`` show) while it waits, then its
service's name (`served_name`) once it serves: so a tool that looks for the stack's services by
command line can tell a spare, importing or waiting, from the one serving.
"""

from __future__ import annotations

import contextlib
import os
import sys
from pathlib import Path
from typing import TextIO

SPARE_ENV = "RAILSTEP_SPARE"  # set (to anything) in a spare's environment
SPARE_NAME = "railstep-spare"  # a waiting spare's process name (at most 15 characters)
GO = "go\n"  # written to a spare's standard input: run now
_COMM = Path("/proc/self/comm")


def wait_if_spare(service: str, stdin: TextIO | None = None) -> bool:
    """If this process was started as a spare: wait for `GO` on ``stdin`` (default: the
    process's standard input) under the process name SPARE_NAME, then take the name
    `served_name(service)`; True to run, False to exit (the input closed first). Not a spare:
    True at once. The variable is removed from the environment so that what the service
    starts is no spare."""
    if os.environ.pop(SPARE_ENV, None) is None:
        return True
    _set_process_name(SPARE_NAME)
    line = (stdin or sys.stdin).readline()
    if line != GO:
        return False
    _set_process_name(served_name(service))
    return True


def served_name(service: str) -> str:
    """The process name a spare takes when it runs as ``service`` (the kernel keeps 15
    characters): how a process started as a spare tells that it serves now."""
    return service[:15]


def is_spare(pid: int | str, service: str) -> bool:
    """Whether process ``pid`` was started as a spare of ``service`` and does not serve (yet):
    it has SPARE_ENV in its initial environment and is not named `served_name(service)`.
    False for a process that is gone (Linux /proc)."""
    proc = Path("/proc") / str(pid)
    try:
        started_as_spare = f"{SPARE_ENV}=".encode() in (proc / "environ").read_bytes()
        return started_as_spare and (proc / "comm").read_text().strip() != served_name(service)
    except OSError:
        return False


def _set_process_name(name: str) -> None:
    with contextlib.suppress(OSError):  # no /proc: the name stays what it is
        _COMM.write_text(name)
