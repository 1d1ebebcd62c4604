"""`railstep operator`: steer the robot from the keyboard (hold to walk) or a joystick.

Modes: hold-to-walk keys (the default, hold.py), goal-nudging keys (``--nudge``, core.py),
a Linux joystick (``--joystick /dev/input/jsN``, operator_cli/joystick/).

Registered by operator_cli.cli as ``"operator": ("operator_cli.keyboard.command", ...)``;
also runs as ``python -m operator_cli.keyboard``.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys

from operator_cli.joystick.mapping import (
    DEFAULT_AXES,
    DEFAULT_DEAD_ZONE,
    DEFAULT_FLIP,
    DEFAULT_STOP_BUTTON,
    STICK_AXES,
    JoystickCore,
    JoystickMapping,
)
from operator_cli.joystick.shell import JoystickShell
from operator_cli.keyboard.core import SOURCE, OperatorCore, OperatorView
from operator_cli.keyboard.hold import (
    DEFAULT_KEY_TIMEOUT_S,
    DEFAULT_SPEED,
    MAX_KEY_TIMEOUT_S,
    MAX_SPEED,
    MIN_KEY_TIMEOUT_S,
    MIN_SPEED,
    HoldCore,
)
from operator_cli.keyboard.shell import OperatorShell
from operator_cli.keyboard.terminal import is_terminal
from services.common.bus import ZenohBus
from services.common.cli import LogLevelError, command_parser, log_level
from services.common.errors import BusError
from services.common.key_bindings import (
    DEFAULT_STEP_LEVEL,
    LINEAR_STEP_INCREMENT_M,
    MAX_STEP_LEVEL,
    MIN_STEP_LEVEL,
)
from services.common.zenoh_config import add_zenoh_arguments

DESCRIPTION = (
    "Steer the robot from the keyboard: hold u i o / j l / m , . to walk (shift: sideways), "
    "let go, k or space to stop, +/- speed, q quits (needs a terminal). --nudge: keys move a "
    "goal instead. --joystick /dev/input/jsN: a joystick steers. Sends heartbeats while it runs."
)

EXIT_NOT_A_TERMINAL = 2
EXIT_BAD_INPUT = 2


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The operator's flags: the mode and its settings, and the zenoh flags."""
    _add_keyboard_arguments(parser.add_argument_group("keyboard"))
    _add_joystick_arguments(parser.add_argument_group("joystick"))
    add_zenoh_arguments(parser, user="operator")


def _add_keyboard_arguments(keys: argparse._ArgumentGroup) -> None:
    """The keyboard modes' flags: hold-to-walk (the default) or --nudge, and their steps."""
    keys.add_argument(
        "--nudge",
        action="store_true",
        help="keys move a pose goal by a step (i j k l, u o turn) instead of hold-to-walk",
    )
    keys.add_argument(
        "--speed",
        type=float,
        default=DEFAULT_SPEED,
        metavar=f"{MIN_SPEED}..{MAX_SPEED}",
        help="hold-to-walk: stick of a held key, a fraction of the largest step "
        "(default %(default)s)",
    )
    keys.add_argument(
        "--key-timeout",
        type=float,
        default=DEFAULT_KEY_TIMEOUT_S,
        metavar="S",
        help=f"hold-to-walk: a key counts as let go S s after its last repeat "
        f"({MIN_KEY_TIMEOUT_S}..{MAX_KEY_TIMEOUT_S}, default %(default)s)",
    )
    keys.add_argument(
        "--step-level",
        type=int,
        default=DEFAULT_STEP_LEVEL,
        choices=range(MIN_STEP_LEVEL, MAX_STEP_LEVEL + 1),
        metavar=f"{MIN_STEP_LEVEL}..{MAX_STEP_LEVEL}",
        help=f"--nudge: initial step size in units of {LINEAR_STEP_INCREMENT_M} m / 0.1 rad "
        "(default %(default)s)",
    )


def _add_joystick_arguments(pad: argparse._ArgumentGroup) -> None:
    """The joystick's flags: its device, axes, dead zone and stop button."""
    pad.add_argument(
        "--joystick",
        metavar="DEVICE",
        default=None,
        help="steer with a Linux joystick (js_event interface, e.g. /dev/input/js0; a FIFO "
        "of js_event records works too); no terminal needed",
    )
    for name in STICK_AXES:
        pad.add_argument(
            f"--axis-{name}",
            type=int,
            default=DEFAULT_AXES[name],
            metavar="N",
            help=f"joystick axis number driving the stick's {name} (default %(default)s)",
        )
    pad.add_argument(
        "--flip",
        type=_axis_list,
        default=",".join(sorted(DEFAULT_FLIP)),
        metavar="AXES",
        help="stick axes whose joystick axis is reversed (comma list of x, y, yaw; '' none): "
        "Linux reports up and left as negative (default %(default)s)",
    )
    pad.add_argument(
        "--dead-zone",
        type=float,
        default=DEFAULT_DEAD_ZONE,
        metavar="F",
        help="fraction of an axis' travel around the centre read as centred (default %(default)s)",
    )
    pad.add_argument(
        "--stop-button",
        type=int,
        default=DEFAULT_STOP_BUTTON,
        metavar="N",
        help="joystick button number that stops the robot (default %(default)s)",
    )


def _axis_list(text: str) -> frozenset[str]:
    names = frozenset(name.strip() for name in text.split(",") if name.strip())
    unknown = names - set(STICK_AXES)
    if unknown:
        raise argparse.ArgumentTypeError(
            f"unknown stick axes {sorted(unknown)}: choose from {', '.join(STICK_AXES)}"
        )
    return names


def run(args: argparse.Namespace) -> int:
    """Run the operator until it quits: 0 (q, Ctrl-C key, hang-up, EOF), 128+signal, 2 on
    bad input or without a terminal (keyboard modes), 1 when the bus or joystick fails."""
    if args.joystick is not None:
        return _run_joystick(args)
    try:
        core: OperatorView = (
            OperatorCore(source=SOURCE, step_level=args.step_level)
            if args.nudge
            else HoldCore(source=SOURCE, speed=args.speed, key_timeout_s=args.key_timeout)
        )
    except ValueError as error:
        print(f"railstep operator: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    for stream in (sys.stdin, sys.stdout):
        if not is_terminal(_fileno(stream)):
            name = "stdin" if stream is sys.stdin else "stdout"
            print(
                f"railstep operator: {name} is not a terminal; run it in an interactive "
                "terminal (the keys are read from stdin, the status screen drawn on stdout)",
                file=sys.stderr,
            )
            return EXIT_NOT_A_TERMINAL
    bus = _open_bus(args)
    if isinstance(bus, int):
        return bus
    with bus:
        return OperatorShell(bus, core, sys.stdin.fileno(), sys.stdout.fileno()).run()


def _run_joystick(args: argparse.Namespace) -> int:
    try:
        mapping = JoystickMapping(
            axes={name: getattr(args, f"axis_{name}") for name in STICK_AXES},
            flip=args.flip,
            dead_zone=args.dead_zone,
            stop_button=args.stop_button,
        )
    except ValueError as error:
        print(f"railstep operator: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    _progress(args, f"opening {args.joystick}...")
    try:
        fd = os.open(args.joystick, os.O_RDONLY)  # a FIFO: waits for its writer
    except KeyboardInterrupt:
        return 130
    except OSError as error:
        print(f"railstep operator: cannot open {args.joystick}: {error.strerror}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        bus = _open_bus(args)
        if isinstance(bus, int):
            return bus
        with bus:
            _progress(
                args,
                "joystick steering (move the sticks through the centre first; "
                f"button {mapping.stop_button} stops)",
            )
            return JoystickShell(bus, JoystickCore(mapping), fd, SOURCE).run()
    finally:
        os.close(fd)


def _open_bus(args: argparse.Namespace) -> ZenohBus | int:
    """The zenoh session, or the exit status when it cannot be opened."""
    _progress(args, "opening the zenoh session...")
    try:
        return ZenohBus.from_args(args)
    except KeyboardInterrupt:  # Ctrl-C while a client waits for its router
        return 130
    except BusError as error:
        print(f"railstep operator: {error}", file=sys.stderr)
        return 1


def _fileno(stream: object) -> int:
    try:
        return stream.fileno()  # type: ignore[attr-defined]
    except (AttributeError, OSError, ValueError):
        return -1


def _progress(args: argparse.Namespace, text: str) -> None:
    """A progress line on stderr, unless -q (or RAILSTEP_LOG_LEVEL) asks for less than info."""
    try:
        shown = log_level(args) <= logging.INFO
    except LogLevelError:
        shown = True
    if shown:
        print(f"railstep operator: {text}", file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    """``python -m operator_cli.keyboard``: the same as ``railstep operator``."""
    parser = command_parser("railstep operator", DESCRIPTION)
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        level = log_level(args)
    except LogLevelError as error:
        print(f"railstep operator: {error}", file=sys.stderr)
        return 2
    logging.basicConfig(level=level, format="railstep operator: %(message)s")
    return run(args)
