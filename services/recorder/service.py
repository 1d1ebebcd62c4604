"""``railstep recorder``: subscribe to every railstep key and write crash-safe MCAP files.

Live, the 200 Hz streams come in blocks (``railstep/robot/ticks``, ``railstep/joint/commands``)
and are written back per tick (``services.recorder.core``); the per-tick keys themselves are
not subscribed to (``schemas.dataflow.RECORDED_LIVE``). Under ``--prefix`` (a replay, which puts
the per-tick keys as recorded) it subscribes to the whole tree.

The shell only: flags, the process (signals, bus, liveliness) and the loop; what is written is
``services.recorder.core``. SIGINT/SIGTERM end the loop and the file is finished properly
(summary and index); after a kill -9 at most the last flush period is lost, and the next
recorder started on the same log directory makes the file whole again before it records
(``railstep log recover`` does the same by hand). Every file carries the run's metadata and
the robot's URDF (``services.recorder.run_info``).
"""

from __future__ import annotations

import argparse
import functools
import logging
import queue
import sys
import threading
import time
from pathlib import Path

from schemas.dataflow import RECORDED_LIVE
from schemas.errors import KeyExprError, MessageError
from schemas.keys import ALL_KEY_EXPR, LATCHED_KEYS, check_prefix
from schemas.rates import MCAP_FLUSH_PERIOD_S
from schemas.registry import decode
from services.common.allocator import allocator_in_use
from services.common.bus import ZenohBus
from services.common.cli import command_parser, railstep_version
from services.common.errors import RailstepError
from services.common.mcap_log import McapLogWriter
from services.common.mcap_recover import recover_in_place, unfinished_recordings
from services.common.process import ServiceProcess
from services.common.rejections import RejectionLog
from services.common.zenoh_config import add_zenoh_arguments
from services.recorder.core import Recorder, RotationPolicy
from services.recorder.run_info import run_attachments, run_metadata

SERVICE = "recorder"
logger = logging.getLogger("railstep.recorder")
TICK_S = 0.1  # duration rotation and the periodic robot body are checked this often


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the recorder's arguments (log directory, rotation size in MiB and duration in s,
    compression, ...) to ``parser``."""
    parser.add_argument("--log-dir", type=Path, default=Path("logs"), help="default ./logs")
    parser.add_argument(
        "--rotate-size-mb",
        type=float,
        default=1024.0,
        metavar="MB",
        help="start a new file past this size (MiB, 0 = never; default 1024)",
    )
    parser.add_argument(
        "--rotate-duration-s",
        type=float,
        default=3600.0,
        metavar="S",
        help="start a new file after this long (s, 0 = never; default 3600)",
    )
    parser.add_argument("--compression", choices=("zstd", "lz4", "none"), default="zstd")
    parser.add_argument(
        "--flush-period-s",
        type=float,
        default=MCAP_FLUSH_PERIOD_S,
        metavar="S",
        help=f"data on disk is never older than this (default {MCAP_FLUSH_PERIOD_S})",
    )
    parser.add_argument(
        "--no-foxglove",
        action="store_true",
        help="record the railstep channels only (no foxglove/* channels for the 3D view)",
    )
    parser.add_argument(
        "--prefix",
        default="",
        help="record PREFIX/railstep/** instead (e.g. 'replay'); topics are stored without it",
    )
    add_zenoh_arguments(parser, user="recorder")


def _check(args: argparse.Namespace) -> str | None:
    try:
        check_prefix(args.prefix)
    except KeyExprError as error:
        return str(error)
    if args.rotate_size_mb < 0 or args.rotate_duration_s < 0:
        return "rotation limits must be >= 0 (0 disables one)"
    if not 0 < args.flush_period_s <= MCAP_FLUSH_PERIOD_S:
        return f"--flush-period-s must be in (0, {MCAP_FLUSH_PERIOD_S}]"
    try:
        args.log_dir.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        return f"cannot create {args.log_dir}: {error.strerror or error}"
    return None


# Messages waiting for the writer before the recorder says it cannot keep up: about a second
# of a stack's traffic at 1x. Each waiting message is a few KB of Python objects.
BACKLOG_WARNING = 1000
# After a stop request the recorder still takes messages until none came for QUIET_S, for at
# most LINGER_S (wall s): the full suite found a Ctrl-C recording short of the robot's last,
# shorter block about once in 15 runs (5 and 9 ticks short).
QUIET_S = 0.1
LINGER_S = 0.3  # well inside the 1 s railstep up gives it before SIGKILL


class Inbox:
    """Hands raw payloads from the bus's receiving thread to one writing thread.

    Why: the writer blocks while it compresses and flushes a chunk (every 0.25 s) and the
    Foxglove derivation runs the FK (~0.4 ms); in the callback that would hold up zenoh's
    receive path. The callback only stamps the receive time and enqueues; validation happens
    on the writing thread too, so the one queue that can grow under load is this one, and it
    is watched. It is not bounded: a bound would drop messages or stall zenoh.
    """

    def __init__(self, recorder: Recorder) -> None:
        self._recorder = recorder
        self._queue: queue.SimpleQueue[tuple[str, bytes, int] | None] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._drain, name="recorder-writer", daemon=True)
        self._warn_at = BACKLOG_WARNING
        self.peak_backlog = 0
        self.last_received_s = time.monotonic()  # when the bus last handed a payload
        self._rejections = RejectionLog(logger)  # a flood of bad payloads: a few lines
        self._thread.start()

    def __call__(self, key: str, payload: bytes) -> None:
        received_ns = time.time_ns()  # receive time, before any wait
        self.last_received_s = time.monotonic()
        self._queue.put((key, payload, received_ns))

    def wait_quiet(self, quiet_s: float, at_most_s: float) -> None:
        """Return once nothing has arrived for ``quiet_s`` (wall s), or after ``at_most_s``."""
        deadline = time.monotonic() + at_most_s
        while (now := time.monotonic()) < deadline and now - self.last_received_s < quiet_s:
            time.sleep(min(quiet_s, deadline - now) / 4)

    def watch_backlog(self) -> None:
        """Log when the writer falls behind: at BACKLOG_WARNING waiting messages, then at each
        doubling, and afresh once it has caught up."""
        backlog = self._queue.qsize()
        self.peak_backlog = max(self.peak_backlog, backlog)
        if backlog >= self._warn_at:
            logger.warning("the writer is %d messages behind: it cannot keep up", backlog)
            self._warn_at = 2 * backlog
        elif backlog < BACKLOG_WARNING // 2:
            self._warn_at = BACKLOG_WARNING

    def close(self) -> None:
        """Write everything already received, then stop the writing thread."""
        self._queue.put(None)
        self._thread.join()

    def _drain(self) -> None:
        while (item := self._queue.get()) is not None:
            key, payload, received_ns = item
            try:
                message = decode(key, payload)
            except MessageError as error:
                self._rejections.reject(key, str(error))
                continue
            try:
                self._recorder.record(key, message, received_ns, payload)
            except Exception:  # one bad message must not end the recording
                logger.exception("cannot record a message on %s", key)


def recorded_key_exprs(prefix: str) -> tuple[str, ...]:
    """What the recorder subscribes to (canonical): the live tree's keys but the per-tick ones
    it gets in blocks; everything (``railstep/**``) under a prefix, where a replay puts the
    per-tick keys as they were recorded."""
    return (ALL_KEY_EXPR,) if prefix else RECORDED_LIVE


def log_allocator(log: logging.Logger) -> None:
    """Log which memory allocator the process runs on; a warning for glibc malloc, whose
    fragmentation makes a long recording's memory creep."""
    allocator = allocator_in_use()
    if allocator == "glibc malloc":
        log.warning(
            "running on glibc malloc: under load the recorder's memory creeps (fragmentation); "
            "install jemalloc (libjemalloc2) and railstep up preloads it"
        )
    else:
        log.info("memory allocator: %s", allocator)


def recover_unfinished(log_dir: Path, log: logging.Logger) -> None:
    """Make whole every file in ``log_dir`` that a killed recorder left unfinished; a file that
    cannot be recovered is left as it was, with a warning."""
    for path in unfinished_recordings(log_dir):
        try:
            result = recover_in_place(path)
        except RailstepError as error:
            log.warning("cannot recover %s, left as it was: %s", path, error)
            continue
        log.warning(
            "recovered %s, left unfinished by an earlier recorder: %d messages kept",
            path,
            result.messages,
        )


def run(args: argparse.Namespace) -> int:
    """Record every railstep key into rotating MCAP files under ``--log-dir`` until stopped,
    recovering files an earlier recorder left unfinished; exit status 0, 1 on a bus error, 2 on bad
    arguments."""
    problem = _check(args)
    if problem is not None:
        print(f"railstep recorder: {problem}", file=sys.stderr)
        return 2
    policy = RotationPolicy(
        max_bytes=round(args.rotate_size_mb * 1024 * 1024) or None,
        max_duration_s=args.rotate_duration_s or None,
    )
    open_writer = functools.partial(
        McapLogWriter,
        compression=args.compression,
        flush_period_s=args.flush_period_s,
        metadata=run_metadata(sys.argv, railstep_version()),
        attachments=run_attachments(),
    )
    try:
        bus = ZenohBus.from_args(args, prefix=args.prefix)
        with ServiceProcess(SERVICE, args, bus=bus) as proc:
            recover_unfinished(args.log_dir, proc.log)
            recorder = Recorder(
                args.log_dir,
                open_writer,
                policy=policy,
                clock_ns=time.time_ns,
                foxglove_channels=not args.no_foxglove,
            )
            recorded = recorded_key_exprs(args.prefix)
            proc.log.info("recording %s into %s", ", ".join(recorded), recorder.current_path)
            log_allocator(proc.log)
            inbox = Inbox(recorder)
            subscriptions = [proc.bus.subscribe_payloads(key, inbox) for key in recorded]
            # The recorder holds the latched keys too (a restarting robot reads them).
            latches = [proc.bus.latch(key) for key in LATCHED_KEYS]
            try:
                while not proc.wait(TICK_S):
                    recorder.tick()
                    inbox.watch_backlog()
                # Stopped last (railstep up, compose): what the others put as they exited (the
                # robot's last, shorter block) may still be on its way through the router.
                inbox.wait_quiet(QUIET_S, LINGER_S)
            finally:
                for latch in latches:
                    latch.close()
                for subscription in subscriptions:
                    subscription.close()
                inbox.close()
                files = recorder.close()
            for path in files:
                proc.log.info("wrote %s", path)
            proc.log.info("the writer was at most %d messages behind", inbox.peak_backlog)
    except RailstepError as error:
        print(f"railstep recorder: {error}", file=sys.stderr)
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``railstep recorder``: parse ``argv`` and run; returns the exit status."""
    parser = command_parser("railstep recorder", __doc__)
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
