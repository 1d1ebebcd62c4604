"""``railstep replay RUN.mcap``: put a recording back on the bus, as ``ros2 bag play`` does.

The shell: flags, reading the file (a file cut short is read linearly, with a note), the bus
(under ``--prefix``, default ``replay``, so old joint commands never reach a live robot), keys
from the terminal and the progress line. When to send what is ``replay_core``.

Keys (stdin a terminal): space pause/resume, right arrow one message while paused, up/down
rate x2 / /2, q quit. SIGINT/SIGTERM stop it cleanly (exit 0).
"""

from __future__ import annotations

import argparse
import os
import select
import sys
import time
from pathlib import Path

from operator_cli.log_tools.delivery import DeliveryWatch
from operator_cli.log_tools.reading import EXIT_BAD_INPUT, LogToolError, Reading
from operator_cli.log_tools.replay_core import (
    QUIT,
    Done,
    Item,
    Player,
    Selection,
    Send,
    Wait,
    apply_key,
    is_replayable,
    parse_keys,
)
from operator_cli.log_tools.replay_core import select as select_items
from operator_cli.raw_terminal import RawMode
from schemas.errors import RailstepError
from schemas.keys import ALL_KEY_EXPR, ROBOT_VIEW_KEY, check_prefix
from services.common.bus import Bus
from services.common.cli import run_standalone
from services.common.errors import RecordingError
from services.common.process import ServiceProcess
from services.common.zenoh_config import add_zenoh_arguments

DEFAULT_PREFIX = "replay"
PROGRESS_PERIOD_S = 0.1  # on a terminal; a pipe gets a line per second
PIPE_PROGRESS_PERIOD_S = 1.0
IDLE_POLL_S = 0.05  # longest sleep: keys and signals are seen this fast


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``railstep replay``'s arguments (recording, rate, window, topic filters, ...) to
    ``parser``."""
    parser.add_argument("recording", type=Path, metavar="RUN.mcap")
    parser.add_argument("--rate", type=float, default=1.0, help="x recorded speed; 0 = max")
    parser.add_argument("--loop", action="store_true", help="start again at the end, forever")
    parser.add_argument("--start-offset", type=float, default=0.0, metavar="S",
                        help="skip the first S seconds of the recording")  # fmt: skip
    parser.add_argument("--duration", type=float, default=None, metavar="D",
                        help="play D seconds of the recording (from the offset)")  # fmt: skip
    parser.add_argument("--topics", nargs="+", default=[], metavar="KEYEXPR",
                        help="only these key expressions, e.g. 'railstep/robot/**'")  # fmt: skip
    parser.add_argument("--exclude", nargs="+", default=[], metavar="KEYEXPR",
                        help="never these key expressions (wins over --topics)")  # fmt: skip
    parser.add_argument(
        "--start-paused", action="store_true", help="wait for space (stdin a terminal)"
    )
    parser.add_argument(
        "--prefix",
        default=DEFAULT_PREFIX,
        help=f"publish under PREFIX/railstep/... (default {DEFAULT_PREFIX!r}; '' = live root)",
    )
    parser.add_argument("--delay", type=float, default=0.3, metavar="S",
                        help="wait before playing, for subscriptions to propagate")  # fmt: skip
    add_zenoh_arguments(parser, user="replay")


def _check(args: argparse.Namespace) -> None:
    if not args.rate >= 0:
        raise LogToolError(f"--rate must be >= 0, got {args.rate}")
    if args.start_offset < 0 or (args.duration is not None and args.duration < 0):
        raise LogToolError("--start-offset and --duration must be >= 0")
    if args.delay < 0:
        raise LogToolError("--delay must be >= 0")
    check_prefix(args.prefix)


def load(reading: Reading) -> list[Item]:
    """Every message of the recording as a replay Item (Foxglove channels included; the
    selection drops what is not a railstep key)."""
    return [Item(r.topic, r.data, r.log_time_ns) for r in reading.records()]


class KeyReader(RawMode):
    """Single keys from a terminal stdin (cbreak: signals still work); nothing otherwise."""

    def __init__(self, fd: int) -> None:
        super().__init__(fd, signals=True, required=False)

    def read(self, timeout_s: float) -> bytes:
        """What was typed within ``timeout_s`` (b'' if nothing); sleeps when inactive."""
        if not self.active:
            time.sleep(max(0.0, timeout_s))
            return b""
        ready, _, _ = select.select([self.fd], [], [], max(0.0, timeout_s))
        return os.read(self.fd, 64) if ready else b""


class ProgressLine:
    """One self-overwriting line on a terminal, a line per second on a pipe."""

    def __init__(self, stream, enabled: bool) -> None:
        self.stream = stream
        self.enabled = enabled
        self.tty = enabled and stream.isatty()
        self._period = PROGRESS_PERIOD_S if self.tty else PIPE_PROGRESS_PERIOD_S
        self._last = -1e9

    def show(self, text: str, now_s: float, *, force: bool = False) -> None:
        """Write ``text`` as the progress line at wall time ``now_s`` (s), at most once per period
        unless ``force``."""
        if not self.enabled or (not force and now_s - self._last < self._period):
            return
        self._last = now_s
        if self.tty:
            self.stream.write("\r" + text + "\x1b[K")
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def end(self) -> None:
        """Finish the self-overwriting line with a newline (terminal only)."""
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


# How long a replay waits, after its last message, to hear it back through the router (s), and
# how long a new subscription may take to reach the router before sending starts.
DELIVERY_TIMEOUT_S = 10.0
NONE_HEARD_TIMEOUT_S = 2.0
SUBSCRIPTION_SETTLE_S = 0.3


def play(
    player: Player,
    bus: Bus,
    proc: ServiceProcess,
    keys: KeyReader,
    progress: ProgressLine,
    watch: DeliveryWatch | None = None,
) -> None:
    """The loop: send what is due, sleep until the next one, read keys, show progress; each
    message sent is noted in ``watch``."""
    clock = time.monotonic

    def send(topic: str, data: bytes) -> None:
        bus.publish_raw(topic, data)
        if watch is not None:
            watch.sent(topic, data)

    while proc.running:
        now = clock()
        action = player.poll(now)
        if isinstance(action, Send):
            send(action.item.topic, action.item.data)
            progress.show(player.progress(now).line(), now)
            continue
        if isinstance(action, Done):
            break
        assert isinstance(action, Wait)
        timeout = IDLE_POLL_S if action.seconds is None else min(action.seconds, IDLE_POLL_S)
        if keys.active:
            typed = keys.read(timeout)
        else:
            proc.wait(timeout)
            typed = b""
        now = clock()
        for command in parse_keys(typed):
            if command == QUIT:
                proc.stop()
                break
            stepped = apply_key(player, command, now)
            if stepped is not None:
                send(stepped.topic, stepped.data)
        progress.show(player.progress(now).line(), now, force=bool(typed))


def run(args: argparse.Namespace) -> int:
    """Replay the recording onto the bus under ``--prefix``; exit status 0, 1 if the last message
    was not heard back through the router (or the bus failed), 2 on bad input."""
    from services.common.bus import ZenohBus

    try:
        items, selection = _selected(args)
    except (RecordingError, LogToolError, RailstepError) as error:
        print(f"railstep replay: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    _announce(args, items, selection)
    try:
        # Every message read is delivered: on a congested link a put waits (the replay slows
        # down) rather than being dropped, as the live periodic streams are; a second session
        # hears them back through the router (see DeliveryWatch).
        bus = ZenohBus.from_args(args, prefix=args.prefix, deliver_all=True)
        echo = ZenohBus.from_args(args, prefix=args.prefix)
    except RailstepError as error:
        print(f"railstep replay: {error}", file=sys.stderr)
        return 1
    watch = DeliveryWatch()
    echo_subscription = echo.subscribe_payloads(ALL_KEY_EXPR, watch.heard)
    started = time.monotonic()
    with echo, ServiceProcess("replay", args, bus=bus) as proc:
        if proc.wait(SUBSCRIPTION_SETTLE_S):
            return 0
        if args.delay and proc.wait(args.delay):
            return 0
        player = Player(
            selection,
            rate=args.rate,
            loop=args.loop,
            paused=args.start_paused,
            now_s=time.monotonic(),
        )
        progress = ProgressLine(sys.stderr, enabled=not args.quiet)
        with KeyReader(sys.stdin.fileno() if sys.stdin else -1) as keys:
            if args.start_paused and not keys.active:
                proc.log.warning("--start-paused without a terminal: only a signal ends it")
            play(player, proc.bus, proc, keys, progress, watch)
        # Nothing heard at all within a moment: the router refuses them (its ACL lets a replay
        # put under replay/ only), so do not wait the full timeout for them.
        through = watch.wait_last_heard(NONE_HEARD_TIMEOUT_S) or (
            watch.heard_count > 0 and watch.wait_last_heard(DELIVERY_TIMEOUT_S)
        )
        echo_subscription.close()
        progress.show(player.progress(time.monotonic()).line(), time.monotonic(), force=True)
        progress.end()
        wall = time.monotonic() - started - args.delay - SUBSCRIPTION_SETTLE_S
        _report(proc, player, watch, through, wall)
    return 0


def _selected(args: argparse.Namespace) -> tuple[list[Item], Selection]:
    """Every railstep message of the recording, and those ``--topics``, ``--exclude``,
    ``--start-offset`` and ``--duration`` select; LogToolError when none is selected."""
    _check(args)
    reading = Reading(args.recording)
    items = load(reading)
    note = reading.truncation_note()
    if note is not None:
        print(note, file=sys.stderr)
    selection = select_items(
        items,
        topics=args.topics,
        exclude=args.exclude,
        start_offset_s=args.start_offset,
        duration_s=args.duration,
    )
    if not selection.items:
        raise LogToolError(
            f"{args.recording}: no railstep message matches the topics and "
            f"window asked for ({len(items)} messages in the file)"
        )
    return items, selection


def _announce(args: argparse.Namespace, items: list[Item], selection: Selection) -> None:
    """Say on stderr what is replayed, what is left out, and under which prefix."""
    skipped = sum(1 for item in items if not is_replayable(item.topic))
    recorded_view = any(item.topic == ROBOT_VIEW_KEY for item in items)
    views = 0 if recorded_view else sum(item.topic == ROBOT_VIEW_KEY for item in selection.items)
    derived_views = f", {views} robot views derived from its states (older recording)" * bool(views)
    print(
        f"replaying {len(selection.items)} of {len(items)} messages "
        f"({selection.duration_s:.3f} s, {skipped} derived foxglove/* left out{derived_views}) "
        f"under {(args.prefix + '/') if args.prefix else ''}railstep/",
        file=sys.stderr,
    )
    if not args.prefix:
        print("warning: --prefix '' replays onto the live railstep root", file=sys.stderr)


def _report(
    proc: ServiceProcess, player: Player, watch: DeliveryWatch, through: bool, wall_s: float
) -> None:
    """Say what was replayed in ``wall_s`` (s), and warn when the router did not pass the last
    message (or any) back."""
    print(
        f"replayed {player.total_sent} messages in {wall_s:.3f} s wall, {player.loops} loops"
        + ("; the last came back through the router" if through else ""),
        file=sys.stderr,
    )
    if not through and watch.heard_count == 0:
        proc.log.warning(
            "none of the %d messages came back through the router: it refused them (a "
            "replay may put under replay/ only) or no router passes them on",
            watch.sent_count,
        )
    elif not through:
        proc.log.warning(
            "the last message did not come back through the router within %.0f s "
            "(%d of %d heard): the end of the replay may not have reached the subscribers",
            DELIVERY_TIMEOUT_S,
            watch.heard_count,
            watch.sent_count,
        )


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``railstep replay``: parse ``argv`` and run; returns the exit status."""
    return run_standalone("railstep replay", __doc__, add_arguments, run, argv)


if __name__ == "__main__":
    sys.exit(main())
