"""Ticks collected into blocks for the recorder (contract v2: `schemas.RobotTicks`,
`schemas.JointCommands`): one zenoh sample per ROBOT_TICKS_PER_BLOCK ticks instead of one per
tick. Used by the robot's and the pattern generator's feeds.

Each tick is stamped on a monotonic wall clock when it is added; the block carries, per tick,
how long before its publication the tick was added (``age_s``, wall s), so the recorder logs each
tick at about the time it would have received it alone, on its own clock (no clock is compared
between processes).

Until the bus knows a subscriber of the key (`Bus.listened`: a robot started before the
recorder), blocks are held, up to BLOCKS_HELD_UNHEARD (the oldest dropped first), and put in
order once one appears, so a recording starts at the first tick. Once heard, blocks are put at
once (a recorder restarting later misses what was put while it was away).
"""

from __future__ import annotations

import logging
import time
from collections import deque
from collections.abc import Callable
from typing import Generic, TypeVar

from schemas.messages import Message
from schemas.rates import BLOCKS_HELD_UNHEARD, ROBOT_TICKS_PER_BLOCK
from services.common.bus import Bus
from services.common.errors import BusError

logger = logging.getLogger("railstep.blocks")
SENT_GRACE_S = 0.05  # wall s, see BlockPublisher.close

Item = TypeVar("Item")


class BlockPublisher(Generic[Item]):
    """Publishes ``make_block([make_tick(item, age_s), ...])`` on ``key`` every ``size`` added
    items (and whatever is held on ``flush``), once someone listens (see the module's
    docstring). Not thread-safe: one loop adds and flushes.

    ``clock``: monotonic wall seconds. A block the bus cannot publish (it closed) is dropped
    with one warning; the ticks after it go on.
    """

    def __init__(
        self,
        bus: Bus,
        key: str,
        make_tick: Callable[[Item, float], object],
        make_block: Callable[[list], Message],
        *,
        size: int = ROBOT_TICKS_PER_BLOCK,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not 1 <= size <= ROBOT_TICKS_PER_BLOCK:
            raise ValueError(f"a block holds 1 to {ROBOT_TICKS_PER_BLOCK} ticks, not {size}")
        self._bus = bus
        self._key = key
        self._make_tick = make_tick
        self._make_block = make_block
        self._size = size
        self._clock = clock
        self._held: list[tuple[Item, float]] = []
        # blocks' ticks (item, when added) held until a subscriber appears, oldest first
        self._unheard: deque[list[tuple[Item, float]]] = deque(maxlen=BLOCKS_HELD_UNHEARD)
        self._heard = False
        self._dropping = False
        self.published = 0  # blocks published

    def add(self, item: Item) -> None:
        """Hold ``item`` (stamped now); publish the block once it holds ``size``."""
        self._held.append((item, self._clock()))
        if len(self._held) >= self._size:
            self.flush()

    def close(self) -> None:
        """Publish what is held (`flush`), then give zenoh SENT_GRACE_S to send it before the
        caller closes the bus: without it the robot's last block was missing from a Ctrl-C
        recording about once in 15 runs."""
        published = self.published
        self.flush()
        if self.published != published:
            time.sleep(SENT_GRACE_S)

    def flush(self) -> None:
        """Publish what is held as one (shorter) block; nothing when nothing is held."""
        if not self._held:
            return
        if len(self._unheard) == self._unheard.maxlen and not self._dropping:
            self._dropping = True  # said once: without a recorder this is the normal case
            logger.info("nobody listens on %s: its oldest held ticks go", self._key)
        self._unheard.append(self._held)
        self._held = []
        try:
            if not self._heard and not self._bus.listened(self._key):
                return  # held: nobody would hear it yet
            self._heard = True
            while self._unheard:
                now = self._clock()  # the ages are taken when the block goes out
                held = self._unheard[0]
                ticks = [self._make_tick(item, round(max(0.0, now - at), 6)) for item, at in held]
                self._bus.publish(self._key, self._make_block(ticks))
                self._unheard.popleft()
                self.published += 1
        except BusError as error:
            lost = sum(len(held) for held in self._unheard)
            logger.warning("lost %d ticks held for %s: %s", lost, self._key, error)
            self._unheard.clear()
