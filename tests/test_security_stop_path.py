"""A stop never depends on the HTTP server: with the api's connections exhausted and its
server frozen, the operator's stop key and its dead-man still stop the robot over zenoh.

The real stack (router, robot in PyBullet, pattern generator, navigator) plus a real
``railstep api`` process, all clients of the router; the keyboard operator in a pty.
"""

import os
import signal
import subprocess

import httpx
import pytest

from schemas import ROBOT_STATE_KEY, STOP_KEY, StopCommand
from tests.processes import client_bus, client_flags, start, stop, walking_stack
from tests.pty_operator import KeyRepeater, PtyOperator
from tests.test_api_zenoh import answers, free_port
from tests.test_bus import Inbox, free_tcp_endpoint, wait_until
from tests.test_operator_stack_e2e import (
    PATIENCE_S,
    STEP_BOUND_M,
    WALKED_M,
    Stack,
    _latest,
    _stands_still,
    walk_and_release,
)
from tests.test_security_http import held_connections

# More than the api's connection cap (services.api.server.DEFAULT_MAX_CONNECTIONS, 4096).
HELD_CONNECTIONS = 4200


def test_with_the_api_exhausted_the_operators_stop_key_and_dead_man_stop_the_robot(tmp_path):
    router = free_tcp_endpoint()
    port = free_port()
    processes = walking_stack(router, ("--speed", "1"))
    log = (tmp_path / "api.log").open("wb")
    api = start(
        "services.api", "--port", str(port), "--expect", "api", *client_flags(router),
        stdout=log, stderr=subprocess.STDOUT,
    )  # fmt: skip
    processes.append(api)
    operator = None
    try:
        with client_bus(router) as bus:
            services = ["robot", "pattern-generator", "navigator", "api"]
            assert bus.wait_for_services(services, PATIENCE_S)
            states, stops = Inbox(), Inbox()
            bus.subscribe(ROBOT_STATE_KEY, states)
            bus.subscribe(STOP_KEY, stops)
            assert wait_until(lambda: len(states.items) > 10, PATIENCE_S)
            with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=2.0) as http:
                assert wait_until(lambda: answers(http), PATIENCE_S), "the api never served"
            stack = Stack(router, bus, states, stops)
            # Its pty first: the reader's select() takes descriptors below 1024 only.
            operator = PtyOperator(router, "--speed", "1.0")
            assert bus.wait_for_services(["operator"], PATIENCE_S)
            with held_connections(port, HELD_CONNECTIONS):
                os.kill(api.pid, signal.SIGSTOP)  # and its server frozen: no HTTP at all
                try:
                    with pytest.raises(httpx.TransportError):
                        httpx.post(f"http://127.0.0.1:{port}/stop", timeout=2.0)
                    # The stop key (space) while walking.
                    assert wait_until(lambda: _stands_still(states), PATIENCE_S)
                    start_x = _latest(states).base[0]
                    held = KeyRepeater(operator, b"i")
                    try:
                        assert wait_until(
                            lambda: _latest(states).base[0] > start_x + WALKED_M, PATIENCE_S
                        ), _latest(states)
                    finally:
                        held.release()
                    stops_before = len(stops.items)
                    operator.send(b" ")
                    stopped_x = _latest(states).base[0]
                    assert wait_until(
                        lambda: any(
                            isinstance(m, StopCommand) and m.source == "operator"
                            for m in stops.messages()[stops_before:]
                        ),
                        PATIENCE_S,
                    ), stops.messages()[stops_before:]
                    assert wait_until(lambda: _stands_still(states), PATIENCE_S)
                    assert _latest(states).base[0] - stopped_x < STEP_BOUND_M
                    # The dead-man: the held key let go, nothing else sent.
                    holds: list[KeyRepeater] = []
                    figures = walk_and_release(
                        stack, lambda: holds.append(KeyRepeater(operator, b"i")),
                        lambda: holds[0].release(),
                    )  # fmt: skip
                    print(f"api frozen with {HELD_CONNECTIONS} connections held: {figures}")
                finally:
                    os.kill(api.pid, signal.SIGCONT)
            operator.send(b"q")
            assert operator.wait() == 0
    finally:
        if operator is not None:
            operator.close()
        stop(processes)
        log.close()
