"""What the robot publishes for everyone but its controller: `StateFeed`.

The robot loop (services/robot/service.py `_loop`) publishes the state its controller needs
each tick itself; everything else it hands to a `StateFeed` once per tick (`tick`) and closes it
at shutdown (`close`, which flushes what is still held). Today that is the joint state and the
decimated view (`railstep/robot/view`, ROBOT_VIEW_RATE_HZ of robot time).
"""

from __future__ import annotations

from schemas import JOINT_STATE_KEY, ROBOT_VIEW_KEY
from services.common.bus import Bus
from services.common.decimate import ViewDecimator
from services.robot.core import TickResult


class StateFeed:
    """Publishes one robot tick's output for the non-controller consumers on `bus`."""

    def __init__(self, bus: Bus) -> None:
        self._bus = bus
        self._view = ViewDecimator()

    def tick(self, out: TickResult) -> None:
        """Publish what tick `out` gives the others: its joint state, its state on the view
        when due."""
        self._bus.publish(JOINT_STATE_KEY, out.joint_state)
        if self._view.due(out.robot_state.t):
            self._bus.publish(ROBOT_VIEW_KEY, out.robot_state)

    def close(self) -> None:
        """Publish whatever is still held (nothing yet); the bus stays open."""
