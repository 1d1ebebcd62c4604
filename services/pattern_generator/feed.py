"""What the pattern generator publishes for everyone but the robot it drives: `CommandFeed`.

The service publishes each JointCommand to the robot itself (the control path); it hands every
command it sent to a `CommandFeed` too (`add`) and closes the feed at shutdown (`close`, which
flushes what is still held), so the recorder's copy of the commands travels apart from the
control path.
"""

from __future__ import annotations

from schemas import JointCommand
from services.common.bus import Bus


class CommandFeed:
    """Collects the joint commands sent to the robot, for the recorder, on `bus`."""

    def __init__(self, bus: Bus) -> None:
        self._bus = bus

    def add(self, command: JointCommand) -> None:
        """`command` was just sent to the robot (nothing else to publish yet)."""

    def close(self) -> None:
        """Publish whatever is still held (nothing yet); the bus stays open."""
