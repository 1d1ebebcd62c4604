"""Ticks collected into blocks for the recorder (contract v2: `schemas.RobotTicks`,
`schemas.JointCommands`): one zenoh sample per ROBOT_TICKS_PER_BLOCK ticks instead of one per
tick. Used by the robot's and the pattern generator's feeds.

Each tick is stamped on a monotonic wall clock when it is added; the block carries, per tick,
how long before its publication the tick was added (``age_s``, wall s), so the recorder logs each
tick at about the time it would have received it alone, on its own clock (no clock is compared
between processes).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Generic, TypeVar

from schemas.messages import Message
from schemas.rates import ROBOT_TICKS_PER_BLOCK
from services.common.bus import Bus
from services.common.errors import BusError

logger = logging.getLogger("railstep.blocks")

Item = TypeVar("Item")


class BlockPublisher(Generic[Item]):
    """Publishes ``make_block([make_tick(item, age_s), ...])`` on ``key`` every ``size`` added
    items (and whatever is held on ``flush``). Not thread-safe: one loop adds and flushes.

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
        self.published = 0  # blocks published

    def add(self, item: Item) -> None:
        """Hold ``item`` (stamped now); publish the block once it holds ``size``."""
        self._held.append((item, self._clock()))
        if len(self._held) >= self._size:
            self.flush()

    def flush(self) -> None:
        """Publish what is held as one (shorter) block; nothing when nothing is held."""
        if not self._held:
            return
        held, self._held = self._held, []
        now = self._clock()
        ticks = [self._make_tick(item, round(max(0.0, now - at), 6)) for item, at in held]
        try:
            self._bus.publish(self._key, self._make_block(ticks))
        except BusError as error:
            logger.warning("lost a block of %d ticks on %s: %s", len(ticks), self._key, error)
            return
        self.published += 1
