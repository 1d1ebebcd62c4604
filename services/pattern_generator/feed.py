"""What the pattern generator publishes for everyone but the robot it drives: `CommandFeed`.

The service publishes each JointCommand to the robot itself (the control path); it hands every
command it sent to a `CommandFeed` too (`add`), which publishes them for the recorder on
`railstep/joint/commands`, ROBOT_TICKS_PER_BLOCK per message, reliably. `flush` (when the
robot went quiet) and `close` (at shutdown) publish the commands still held.
"""

from __future__ import annotations

from schemas import JOINT_COMMANDS_KEY, CommandTick, JointCommand, JointCommands
from services.common.blocks import BlockPublisher
from services.common.bus import Bus


def command_tick(command: JointCommand, age_s: float) -> CommandTick:
    """`command` as a block's CommandTick, sent `age_s` wall seconds before the block."""
    return CommandTick(command=command, age_s=age_s)


def joint_commands(ticks: list[CommandTick]) -> JointCommands:
    """The block of `ticks` (oldest first), stamped with the last command's t."""
    return JointCommands(t=ticks[-1].command.t, ticks=tuple(ticks))


class CommandFeed:
    """Collects the joint commands sent to the robot into the recorder's blocks on `bus`."""

    def __init__(self, bus: Bus) -> None:
        self._blocks = BlockPublisher(bus, JOINT_COMMANDS_KEY, command_tick, joint_commands)

    def add(self, command: JointCommand) -> None:
        """`command` was just sent to the robot."""
        self._blocks.add(command)

    def flush(self) -> None:
        """Publish the commands held now (the robot is quiet: no reason to hold them)."""
        self._blocks.flush()

    def close(self) -> None:
        """Publish the commands still held; the bus stays open."""
        self._blocks.close()
