"""What ``railstep replay`` sends when: pure, no Zenoh, the clock passed in (seconds).

Playback follows the recording's ``log_time`` (receive time): a message recorded ``d`` seconds
after the window start is sent ``d / rate`` seconds after playback started, on an absolute
schedule, so a late send never shifts the ones after it (a slow publisher catches up instead).
``rate == 0`` sends as fast as possible. Pausing freezes the playback clock where it is; a step
sends the next message and moves the clock to it; a rate change keeps the current position.

The window is ``[file start + start_offset, + duration]`` with the file start being its first
message on any topic, as ``ros2 bag play --start-offset`` counts it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from operator_cli.keyboard.decoding import KeyDecoder
from schemas.keys import ROBOT_STATE_KEY, ROBOT_VIEW_KEY, ROOT
from services.common.decimate import ViewDecimator

RATE_MIN, RATE_MAX = 1 / 64, 64.0  # up/down keys stop doubling or halving here


# -- key expressions (zenoh's chunk wildcards, without a session) ------------------------------


def _match(pattern: list[str], chunks: list[str]) -> bool:
    if not pattern:
        return not chunks
    head, rest = pattern[0], pattern[1:]
    if head == "**":
        return any(_match(rest, chunks[index:]) for index in range(len(chunks) + 1))
    if not chunks:
        return False
    return (head == "*" or head == chunks[0]) and _match(rest, chunks[1:])


def key_matches(key_expr: str, key: str) -> bool:
    """Whether concrete ``key`` is in ``key_expr``: ``*`` is one chunk, ``**`` any number
    (zero included), as in zenoh; ``railstep/**`` holds ``railstep/robot/state``."""
    return _match(key_expr.strip("/").split("/"), key.strip("/").split("/"))


def is_replayable(topic: str) -> bool:
    """Only railstep keys go back on the bus (not the recorder's derived ``foxglove/*``)."""
    return topic == ROOT or topic.startswith(ROOT + "/")


# -- what to play --------------------------------------------------------------------------------


@dataclass(frozen=True)
class Item:
    """One message to replay: canonical key, payload as recorded, log time (ns)."""

    topic: str
    data: bytes
    time_ns: int


@dataclass(frozen=True)
class Selection:
    """The messages in the window, in log-time order, and the window's own bounds (ns)."""

    items: tuple[Item, ...]
    start_ns: int
    end_ns: int

    @property
    def duration_s(self) -> float:
        """Length of the window (s of recording), 0 for an empty one."""
        return max(0, self.end_ns - self.start_ns) / 1e9


def with_robot_view(items: Sequence[Item]) -> list[Item]:
    """``items`` plus, for a recording made before the decimated view existed (no
    ``railstep/robot/view`` in it), that view derived from its robot states by the robot's own
    rule (`ViewDecimator`), each right after the state it repeats: the monitor, navigator and
    api of a replay follow the view. A recording that has the view is returned as it is."""
    if any(item.topic == ROBOT_VIEW_KEY for item in items):
        return list(items)
    view = ViewDecimator()
    out: list[Item] = []
    for item in items:
        out.append(item)
        if item.topic != ROBOT_STATE_KEY:
            continue
        try:
            t = float(json.loads(item.data)["t"])
        except (ValueError, KeyError, TypeError):  # not a state: replayed as recorded, no view
            continue
        if view.due(t):
            out.append(Item(ROBOT_VIEW_KEY, item.data, item.time_ns))
    return out


def select(
    items: Iterable[Item],
    *,
    topics: Sequence[str] = (),
    exclude: Sequence[str] = (),
    start_offset_s: float = 0.0,
    duration_s: float | None = None,
) -> Selection:
    """The replayable items inside the window, filtered by key expressions (``topics`` empty =
    every railstep key; ``exclude`` wins over ``topics``). An old recording's robot states are
    joined by their decimated view (`with_robot_view`)."""
    # stable: ties keep file order
    everything = sorted(with_robot_view(list(items)), key=lambda item: item.time_ns)
    if not everything:
        return Selection((), 0, 0)
    start = everything[0].time_ns + round(start_offset_s * 1e9)
    end = everything[-1].time_ns if duration_s is None else start + round(duration_s * 1e9)
    chosen = tuple(
        item
        for item in everything
        if start <= item.time_ns <= end
        and is_replayable(item.topic)
        and (not topics or any(key_matches(expr, item.topic) for expr in topics))
        and not any(key_matches(expr, item.topic) for expr in exclude)
    )
    last = everything[-1].time_ns if duration_s is None else end
    return Selection(chosen, start, max(start, min(end, last)))


# -- the player ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Send:
    """The player's answer to a poll: send ``item`` now."""

    item: Item


@dataclass(frozen=True)
class Wait:
    """Nothing due: poll again within ``seconds`` (None: only a key can change anything)."""

    seconds: float | None


@dataclass(frozen=True)
class Done:
    """The player's answer to a poll: every item is sent and it does not loop."""

    pass


Action = Send | Wait | Done


@dataclass(frozen=True)
class Progress:
    """Where playback stands: position and window length (s of recording), rate (0 = max),
    messages sent in this loop of ``total``, and loops completed."""

    position_s: float  # playback position from the window start (s of recording)
    duration_s: float
    rate: float
    paused: bool
    sent: int
    total: int
    loops: int

    def line(self) -> str:
        """One human line for the terminal, e.g.
        ``playing    1.234 / 5.000 s  rate x2  sent 10/40  loop 0``."""
        rate = "max" if self.rate == 0 else f"x{self.rate:g}"
        state = "paused" if self.paused else "playing"
        return (
            f"{state} {self.position_s:8.3f} / {self.duration_s:.3f} s  rate {rate}  "
            f"sent {self.sent}/{self.total}  loop {self.loops}"
        )


class Player:
    """Decides, at each ``poll(now_s)``, whether a message is due; keys change its state."""

    def __init__(
        self,
        selection: Selection,
        *,
        rate: float = 1.0,
        loop: bool = False,
        paused: bool = False,
        now_s: float = 0.0,
    ) -> None:
        if not (rate >= 0 and math.isfinite(rate)):
            raise ValueError(f"rate must be finite and >= 0, got {rate}")
        self.selection = selection
        self.rate = rate
        self.loop = loop
        self.paused = paused
        self.loops = 0
        self.sent = 0  # messages sent in the current loop
        self.total_sent = 0
        self._index = 0
        self._anchor_wall = now_s
        self._anchor_bag_ns = selection.start_ns

    # -- the clock -------------------------------------------------------------------------
    def position_ns(self, now_s: float) -> int:
        """Playback position (recording log time, ns) at wall time ``now_s``."""
        if self.paused or self.rate == 0:
            return self._anchor_bag_ns
        elapsed_ns = round((now_s - self._anchor_wall) * self.rate * 1e9)
        return self._anchor_bag_ns + max(0, elapsed_ns)

    def _reanchor(self, now_s: float) -> None:
        self._anchor_bag_ns = self.position_ns(now_s)
        self._anchor_wall = now_s

    # -- playing ---------------------------------------------------------------------------
    def poll(self, now_s: float) -> Action:
        """What to do at wall time ``now_s`` (s, monotonic): send the next due item, wait, or
        stop; at the end of a looping selection it starts the next loop."""
        items = self.selection.items
        if self._index >= len(items):
            if not (self.loop and items):
                return Done()
            self._restart(now_s)
        if self.paused:
            return Wait(None)
        item = items[self._index]
        if self.rate > 0:
            due = self._anchor_wall + (item.time_ns - self._anchor_bag_ns) / 1e9 / self.rate
            if now_s < due:
                return Wait(due - now_s)
        else:
            self._anchor_bag_ns = item.time_ns
        return Send(self._take())

    def _take(self) -> Item:
        item = self.selection.items[self._index]
        self._index += 1
        self.sent += 1
        self.total_sent += 1
        return item

    def _restart(self, now_s: float) -> None:
        self._index = 0
        self.sent = 0
        self.loops += 1
        self._anchor_bag_ns = self.selection.start_ns
        self._anchor_wall = now_s

    @property
    def finished(self) -> bool:
        """True once every item is sent and the player does not loop."""
        return self._index >= len(self.selection.items) and not (self.loop and self.selection.items)

    # -- keys ------------------------------------------------------------------------------
    def toggle_pause(self, now_s: float) -> None:
        """Pause or resume at wall time ``now_s`` (s), keeping the playback position."""
        self._reanchor(now_s)
        self.paused = not self.paused

    def step(self, now_s: float) -> Item | None:
        """While paused: the next message, to send now (the clock moves to it); else None."""
        if not self.paused:
            return None
        if self._index >= len(self.selection.items):
            if not (self.loop and self.selection.items):
                return None
            self._restart(now_s)
        item = self._take()
        self._anchor_bag_ns = item.time_ns
        self._anchor_wall = now_s
        return item

    def set_rate(self, rate: float, now_s: float) -> None:
        """Play at ``rate`` from the current position on."""
        if not (rate >= 0 and math.isfinite(rate)):
            raise ValueError(f"rate must be finite and >= 0, got {rate}")
        self._reanchor(now_s)
        self.rate = rate

    def faster(self, now_s: float) -> None:
        """Double the rate (up to ``RATE_MAX``); max speed (rate 0) stays as it is."""
        if self.rate > 0:
            self.set_rate(min(RATE_MAX, self.rate * 2), now_s)

    def slower(self, now_s: float) -> None:
        """Halve the rate (down to ``RATE_MIN``); max speed (rate 0) stays as it is."""
        if self.rate > 0:
            self.set_rate(max(RATE_MIN, self.rate / 2), now_s)

    def progress(self, now_s: float) -> Progress:
        """The `Progress` at wall time ``now_s`` (s), position clamped to the window."""
        selection = self.selection
        position = min(max(self.position_ns(now_s), selection.start_ns), selection.end_ns)
        return Progress(
            (position - selection.start_ns) / 1e9,
            selection.duration_s,
            self.rate,
            self.paused,
            self.sent,
            len(selection.items),
            self.loops,
        )


# -- keys from a terminal ----------------------------------------------------------------------

PAUSE, STEP, FASTER, SLOWER, QUIT = "pause", "step", "faster", "slower", "quit"
_KEYS = {" ": PAUSE, "RIGHT": STEP, "UP": FASTER, "DOWN": SLOWER, "q": QUIT}
"""Key tokens (the operator's KeyDecoder: arrows in either cursor mode) -> commands."""


def parse_keys(data: bytes) -> list[str]:
    """The commands in what the terminal sent (unknown keys and sequences ignored)."""
    return [_KEYS[token] for token in KeyDecoder().feed(data) if token in _KEYS]


def apply_key(player: Player, command: str, now_s: float) -> Item | None:
    """Change ``player`` as ``command`` says; a step returns the message to send now."""
    if command == PAUSE:
        player.toggle_pause(now_s)
    elif command == STEP:
        return player.step(now_s)
    elif command == FASTER:
        player.faster(now_s)
    elif command == SLOWER:
        player.slower(now_s)
    return None
