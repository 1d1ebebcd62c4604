"""The process supervisor of `railstep up`: each service its own OS process, restarted with
back-off when it dies (by its warm spare where it has one: services/supervisor/spare.py),
stopped in order (the recorder last, so the log holds the end)."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from services.supervisor.policy import RestartPolicy
from services.supervisor.spare import GO, SPARE_ENV

log = logging.getLogger("railstep.up")
# A spare is started once its service has run this long (wall s), and at most one spare every
# SPARE_STAGGER_S: its imports (0.5-1 s of CPU) stay off the stack's start and off a restart,
# and off the walk's recovery after one (the issue 16 goal: walking on within 3 s). Measured
# with a kill every 10-12 s (tests/test_failsafe_kills.py, 5x): at 10 s the next kill often
# came while the spare still imported (median 0.8-1.3 s from a kill to the successor's first
# log line); at 3 s its imports competed with the recovery (router: walking on median 1.1 ->
# 3.2 s). 6 s is after the recovery and, with 1-2 s of imports, before a kill 10 s on.
SPARE_AFTER_S = 6.0
SPARE_STAGGER_S = 2.0


@dataclass
class ProcessSpec:
    """One process `railstep up` runs: its name, command line, whether it stops after the others,
    and environment variables on top of the supervisor's own."""

    name: str
    argv: Sequence[str]
    stop_last: bool = False  # the router and the recorder outlive the others
    env: Mapping[str, str] = field(default_factory=dict)  # on top of the supervisor's own
    spare: bool = False  # keep a warm spare to restart it (its program calls wait_if_spare)


@dataclass
class Supervised:
    """A ProcessSpec with its running process (None while it waits to restart), when it started
    (monotonic s), when it is due to restart, its restart count and back-off policy."""

    spec: ProcessSpec
    process: subprocess.Popen | None = None
    spare: subprocess.Popen | None = None  # started, imported, waiting for GO
    started_at: float = 0.0
    restart_at: float | None = None
    restarts: int = 0
    policy: RestartPolicy = field(default_factory=RestartPolicy)


class Supervisor:
    """Starts every process of the stack, restarts one that dies after its policy's back-off, and
    stops them all in order."""

    def __init__(self, specs: Sequence[ProcessSpec], env: dict[str, str] | None = None) -> None:
        self.children = [Supervised(spec) for spec in specs]
        self._env = {**os.environ, **(env or {}), "PYTHONUNBUFFERED": "1"}
        self._last_spare_at = -SPARE_STAGGER_S  # monotonic s

    def start(self) -> None:
        """Spawn every child once, in the order given (the router first)."""
        for child in self.children:
            self._spawn(child)

    def pids(self) -> dict[str, int]:
        """The pid of each child process running now, by service name."""
        return {c.spec.name: c.process.pid for c in self.children if c.process is not None}

    def poll(self, now: float) -> None:
        """Notice deaths, restart what is due."""
        for child in self.children:
            if child.process is not None and child.process.poll() is not None:
                code = child.process.returncode
                delay = child.policy.delay_after_exit(now - child.started_at)
                log.warning("%s exited with %s; restarting in %.1f s", child.spec.name, code, delay)
                child.process, child.restart_at = None, now + delay
            if child.process is None and child.restart_at is not None and now >= child.restart_at:
                child.restarts += 1
                if not self._activate_spare(child):
                    self._spawn(child)
        self._keep_spares(now)

    def spare_pids(self) -> dict[str, int]:
        """The pid of each waiting spare, by service name."""
        return {c.spec.name: c.spare.pid for c in self.children if c.spare is not None}

    def _keep_spares(self, now: float) -> None:
        """Start one missing spare if one is due (see SPARE_AFTER_S); forget dead ones."""
        for child in self.children:
            if child.spare is not None and child.spare.poll() is not None:
                log.warning("%s's spare exited with %s", child.spec.name, child.spare.returncode)
                child.spare = None
        if now - self._last_spare_at < SPARE_STAGGER_S:
            return
        for child in self.children:
            if self._spare_due(child, now):
                child.spare = self._popen(child, spare=True)
                self._last_spare_at = now
                log.debug("%s's spare started (pid %d)", child.spec.name, child.spare.pid)
                return

    @staticmethod
    def _spare_due(child: Supervised, now: float) -> bool:
        """Whether ``child`` wants a spare now: it keeps one, has none, and has served
        SPARE_AFTER_S."""
        if not child.spec.spare or child.spare is not None or child.process is None:
            return False
        return child.process.poll() is None and now - child.started_at >= SPARE_AFTER_S

    def _activate_spare(self, child: Supervised) -> bool:
        """Run ``child``'s spare as the service; False if it has none ready."""
        spare, child.spare = child.spare, None
        if spare is None or spare.poll() is not None:
            return False
        try:
            spare.stdin.write(GO.encode())
            spare.stdin.close()
        except OSError:  # it died just now
            spare.kill()
            spare.wait()
            return False
        child.process = spare
        child.started_at, child.restart_at = time.monotonic(), None
        log.info("%s started (pid %d, its warm spare)", child.spec.name, spare.pid)
        return True

    def stop(self, grace_s: float = 1.0) -> None:
        """SIGTERM the services together, then each stop-last one in reverse start order (the
        recorder, which takes what is still in flight, then the router); SIGKILL what lingers
        past `grace_s` (wall s)."""
        self._stop_spares()
        self._terminate([c for c in self.children if not c.spec.stop_last], grace_s)
        for child in reversed([c for c in self.children if c.spec.stop_last]):
            self._terminate([child], grace_s)

    def _terminate(self, children: list[Supervised], grace_s: float) -> None:
        for child in children:
            child.restart_at = None
            if child.process is not None and child.process.poll() is None:
                child.process.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + grace_s
        for child in children:
            if child.process is None:
                continue
            try:
                child.process.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                log.warning("%s did not stop within %.1f s: killed", child.spec.name, grace_s)
                child.process.kill()
                child.process.wait()

    def _stop_spares(self) -> None:
        """End every waiting spare (it holds nothing: SIGKILL)."""
        spares = [c.spare for c in self.children if c.spare is not None]
        for child in self.children:
            child.spare = None
        for spare in spares:
            spare.kill()
        for spare in spares:
            spare.wait()

    def _spawn(self, child: Supervised) -> None:
        child.process = self._popen(child, spare=False)
        child.started_at, child.restart_at = time.monotonic(), None
        log.info("%s started (pid %d)", child.spec.name, child.process.pid)

    def _popen(self, child: Supervised, *, spare: bool) -> subprocess.Popen:
        # A new session: the terminal's Ctrl-C reaches `up` alone, which stops them in order.
        env = {**self._env, **child.spec.env, **({SPARE_ENV: "1"} if spare else {})}
        stdin = subprocess.PIPE if spare else None  # a spare waits for GO there
        return subprocess.Popen(child.spec.argv, env=env, start_new_session=True, stdin=stdin)
