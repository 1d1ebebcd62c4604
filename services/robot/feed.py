"""What the robot publishes for everyone but its controller: `StateFeed`.

The robot loop (services/robot/service.py `_loop`) publishes the state its controller needs
each tick itself; everything else it hands to a `StateFeed` once per tick (`tick`) and closes it
at shutdown (`close`, which flushes the ticks still held):

- the decimated view, `railstep/robot/view` (the state once per view period of robot time,
  `schemas.rates.robot_view_period_s` of the robot's pace: ROBOT_VIEW_RATE_HZ of robot time
  at real time, of wall time when paced faster; the api, monitor, navigator; latched for a
  respawning robot);
- the recorder's blocks, `railstep/robot/ticks`: every tick's state and joint measurements,
  ROBOT_TICKS_PER_BLOCK ticks per message, published reliably.
"""

from __future__ import annotations

from schemas import ROBOT_TICKS_KEY, ROBOT_VIEW_KEY, ROBOT_VIEW_PERIOD_S, RobotTick, RobotTicks
from services.common.blocks import BlockPublisher
from services.common.bus import Bus
from services.common.decimate import ViewDecimator
from services.robot.core import TickResult


def robot_tick(out: TickResult, age_s: float) -> RobotTick:
    """Tick `out` as a block's RobotTick, measured `age_s` wall seconds before the block."""
    return RobotTick(
        state=out.robot_state, positions=out.positions, velocities=out.velocities, age_s=age_s
    )


def robot_ticks(ticks: list[RobotTick]) -> RobotTicks:
    """The block of `ticks` (oldest first), stamped with the last one's robot time."""
    return RobotTicks(t=ticks[-1].state.t, ticks=tuple(ticks))


class StateFeed:
    """Publishes one robot tick's output for the non-controller consumers on `bus`; the view
    once per `view_period_s` (s of robot time)."""

    def __init__(self, bus: Bus, view_period_s: float = ROBOT_VIEW_PERIOD_S) -> None:
        self._bus = bus
        self._view = ViewDecimator(view_period_s)
        self._blocks = BlockPublisher(bus, ROBOT_TICKS_KEY, robot_tick, robot_ticks)

    def tick(self, out: TickResult) -> None:
        """Hand on tick `out`: into the recorder's block, on the view when due."""
        self._blocks.add(out)
        if self._view.due(out.robot_state.t):
            self._bus.publish(ROBOT_VIEW_KEY, out.robot_state)

    def close(self) -> None:
        """Publish the ticks still held (a shorter block); the bus stays open."""
        self._blocks.close()
