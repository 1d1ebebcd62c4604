"""The goal-nudging keys (``railstep operator --nudge``) and their step sizes.

A neutral module, so that the keyboard operator (operator_cli) and the web monitor (the api)
offer the same keys without the api importing the operator: a key names a Command; a move
command shifts the goal by (forward, left, turn) steps in the robot's frame; the step size
is a level times LINEAR_STEP_INCREMENT_M (m) and ANGULAR_STEP_INCREMENT_RAD (rad).
"""

from __future__ import annotations

import enum

# Step size: one level scales both steps, so +/- keeps moves and turns in proportion.
LINEAR_STEP_INCREMENT_M = 0.05
ANGULAR_STEP_INCREMENT_RAD = 0.1
MIN_STEP_LEVEL = 1  # 0.05 m / 0.1 rad: finer than the robot can place a foot anyway
MAX_STEP_LEVEL = 10  # 0.5 m / 1.0 rad per key press: a repeating key must not fling the goal
DEFAULT_STEP_LEVEL = 2  # 0.1 m / 0.2 rad

# How far the target may lead the measured base (m). A held key repeats ~30 times a second
# and a terminal reports no key release: without a bound, holding `i` for a few seconds
# would send the goal metres away, and the robot would walk on after the key is let go.
MAX_LEAD_M = 1.5

# A robot state older than this is shown as stale: the robot publishes at >= 100 Hz.
STALE_STATE_S = 0.5


class Command(enum.Enum):
    """What a key asks for."""

    FORWARD = "forward"
    BACK = "back"
    LEFT = "left"
    RIGHT = "right"
    TURN_LEFT = "turn left"
    TURN_RIGHT = "turn right"
    STEP_UP = "step size up"
    STEP_DOWN = "step size down"
    STOP = "stop"
    QUIT = "quit"
    HELP = "help"


# Move commands -> (forward, left, turn) in units of (linear, linear, angular) step.
MOVES: dict[Command, tuple[int, int, int]] = {
    Command.FORWARD: (1, 0, 0),
    Command.BACK: (-1, 0, 0),
    Command.LEFT: (0, 1, 0),
    Command.RIGHT: (0, -1, 0),
    Command.TURN_LEFT: (0, 0, 1),
    Command.TURN_RIGHT: (0, 0, -1),
}

# Key tokens (from KeyDecoder) -> commands. Letters are matched case-insensitively.
KEYMAP: dict[str, Command] = {
    "i": Command.FORWARD,
    "UP": Command.FORWARD,
    "k": Command.BACK,
    "DOWN": Command.BACK,
    "j": Command.LEFT,
    "LEFT": Command.LEFT,
    "l": Command.RIGHT,
    "RIGHT": Command.RIGHT,
    "u": Command.TURN_LEFT,
    "o": Command.TURN_RIGHT,
    "+": Command.STEP_UP,
    "=": Command.STEP_UP,  # the unshifted '+' key
    "-": Command.STEP_DOWN,
    "_": Command.STEP_DOWN,
    " ": Command.STOP,
    "q": Command.QUIT,
    "\x03": Command.QUIT,  # Ctrl-C, should the terminal deliver it as a byte
    "\x04": Command.QUIT,  # Ctrl-D
    "?": Command.HELP,
    "h": Command.HELP,
}


def command_for(token: str) -> Command | None:
    """The command bound to a key token, None for an unbound key."""
    return KEYMAP.get(token) or KEYMAP.get(token.lower())
