"""The supervisor's warm spares (services/supervisor/spare.py), on real processes: a service
that has served SPARE_AFTER_S gets a spare, waiting under SPARE_NAME; killed, it is replaced
by that very spare (no new interpreter), which takes the service's name; a new spare follows;
stopping leaves no process behind."""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

import pytest

from services.supervisor import supervisor as supervisor_module
from services.supervisor.spare import SPARE_ENV, SPARE_NAME, served_name, wait_if_spare
from services.supervisor.supervisor import ProcessSpec, Supervisor

PATIENCE_S = 30.0  # wall s: a safety net for a loaded machine
SERVICE = "sleeper"
# A service in miniature: waits as a spare if started as one, then serves (sleeps).
PROGRAM = f"""
import sys, time
from services.supervisor.spare import wait_if_spare
if not wait_if_spare({SERVICE!r}):
    sys.exit(0)
time.sleep(120)
"""


def comm(pid: int) -> str:
    return Path(f"/proc/{pid}/comm").read_text().strip()


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def poll_until(supervisor: Supervisor, condition) -> bool:
    deadline = time.monotonic() + PATIENCE_S
    while time.monotonic() < deadline:
        supervisor.poll(time.monotonic())
        if condition():
            return True
        time.sleep(0.05)
    return False


@pytest.fixture
def supervisor(monkeypatch):
    monkeypatch.setattr(supervisor_module, "SPARE_AFTER_S", 0.3)
    monkeypatch.setattr(supervisor_module, "SPARE_STAGGER_S", 0.1)
    spec = ProcessSpec(SERVICE, [sys.executable, "-c", PROGRAM], spare=True)
    env = {"PYTHONPATH": os.pathsep.join(sys.path)}
    made = Supervisor([spec], env=env)
    made.start()
    yield made
    made.stop(grace_s=2.0)


def test_a_killed_service_is_replaced_by_its_waiting_spare_and_a_new_spare_follows(supervisor):
    first = supervisor.pids()[SERVICE]
    assert poll_until(supervisor, lambda: SERVICE in supervisor.spare_pids())
    spare = supervisor.spare_pids()[SERVICE]
    assert poll_until(supervisor, lambda: comm(spare) == SPARE_NAME)  # imported, waiting
    os.kill(first, signal.SIGKILL)
    assert poll_until(supervisor, lambda: supervisor.pids().get(SERVICE) == spare)
    assert poll_until(supervisor, lambda: comm(spare) == served_name(SERVICE))
    assert alive(spare)
    assert poll_until(supervisor, lambda: supervisor.spare_pids().get(SERVICE, spare) != spare)
    second_spare = supervisor.spare_pids()[SERVICE]
    supervisor.stop(grace_s=2.0)
    assert not alive(spare) and not alive(second_spare)


def test_a_service_that_keeps_no_spare_restarts_from_a_fresh_process(monkeypatch):
    monkeypatch.setattr(supervisor_module, "SPARE_AFTER_S", 0.0)
    spec = ProcessSpec(SERVICE, [sys.executable, "-c", PROGRAM])
    made = Supervisor([spec], env={"PYTHONPATH": os.pathsep.join(sys.path)})
    made.start()
    try:
        first = made.pids()[SERVICE]
        os.kill(first, signal.SIGKILL)
        assert poll_until(made, lambda: made.pids().get(SERVICE, first) != first)
        assert made.spare_pids() == {}
    finally:
        made.stop(grace_s=2.0)


def test_a_spare_whose_input_closes_exits_without_serving(monkeypatch, tmp_path):
    closed = tmp_path / "empty"
    closed.write_text("")
    monkeypatch.setenv(SPARE_ENV, "1")
    name = comm(os.getpid())
    try:
        with closed.open() as stdin:
            assert wait_if_spare(SERVICE, stdin) is False
        assert comm(os.getpid()) == SPARE_NAME
    finally:
        Path("/proc/self/comm").write_text(name)  # this is pytest's process
    assert SPARE_ENV not in os.environ  # what it would start is no spare


def test_a_process_started_normally_runs_at_once(monkeypatch):
    monkeypatch.delenv(SPARE_ENV, raising=False)
    assert wait_if_spare(SERVICE, stdin=None) is True
