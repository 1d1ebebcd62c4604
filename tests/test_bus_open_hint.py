"""A client that cannot reach its router says why after a few seconds, instead of waiting
silently: the most common cause is credentials that the router does not take (railstep up's
passwords presented to an open router, or none to a secured one)."""

from __future__ import annotations

import subprocess
import sys
import time

from services.common.credentials import ensure_credentials
from services.common.zenoh_config import build_zenoh_config, waiting_hint, with_credentials
from tests import processes
from tests.test_bus import free_tcp_endpoint


def test_a_client_with_credentials_says_an_open_router_refuses_them(tmp_path):
    state = tmp_path / "state"
    ensure_credentials(state)
    router = free_tcp_endpoint()
    started = [processes.start("services.router", "--listen", router)]
    try:
        navigator = subprocess.Popen(
            [sys.executable, "-m", "operator_cli.cli", "navigator", "--state-dir", str(state),
             *processes.client_flags(router)],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        started.append(navigator)
        deadline, lines = time.monotonic() + 30.0, []
        while time.monotonic() < deadline:
            line = navigator.stderr.readline()
            lines.append(line)
            if "still connecting" in line or not line:
                break
        hint = lines[-1]
        assert "still connecting to the router at " + router in hint, lines
        assert "as bus user navigator" in hint and "pass --insecure" in hint
    finally:
        processes.stop(started)


def test_a_client_without_credentials_is_told_a_secured_router_needs_them():
    config = build_zenoh_config(mode="client", connect=["tcp/127.0.0.1:1"])
    hint = waiting_hint(config, 5.0)
    assert hint.startswith("still connecting to the router at tcp/127.0.0.1:1 after 5 s")
    assert "without credentials" in hint and "drop --insecure" in hint


def test_the_hint_names_the_user_it_presents(tmp_path):
    state = tmp_path / "state"
    ensure_credentials(state)
    config = with_credentials(
        build_zenoh_config(mode="client", connect=["tcp/127.0.0.1:1"]), "robot", state
    )
    assert "as bus user robot" in waiting_hint(config, 5.0)
