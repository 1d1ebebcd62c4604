"""The modules `make test` runs in parallel (tests/conftest.py PURE_MODULES) are pure: each
exists, and none starts a process, opens a socket or a zenoh session, or waits on a clock (the
things that make a test's outcome depend on what else the machine runs)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tests.conftest import PURE_MODULES

TESTS = Path(__file__).resolve().parent
# What an impure test uses: processes, sockets, zenoh, servers, browsers, wall-clock waits.
IMPURE = re.compile(
    r"subprocess|Popen|multiprocessing|os\.fork|tests\.processes|tests\.servers|zenoh|"
    r"uvicorn|playwright|chromium|pty_operator|api_harness|free_tcp_endpoint|\bsocket\b|"
    r"time\.sleep|wait_until|threading"
)


@pytest.mark.parametrize("module", sorted(PURE_MODULES))
def test_a_pure_module_uses_no_process_socket_bus_or_clock(module: str) -> None:
    source = (TESTS / f"{module}.py").read_text()
    found = sorted(set(IMPURE.findall(source)))
    assert found == [], f"{module} uses {found}: not pure (remove it from PURE_MODULES)"


def test_the_marker_is_declared() -> None:
    text = (TESTS.parent / "pyproject.toml").read_text()
    assert '"pure:' in text
