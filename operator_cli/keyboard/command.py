"""`railstep operator`: steer the robot's target COM from the keyboard.

Registered by operator_cli.cli as ``"operator": ("operator_cli.keyboard.command", ...)``;
also runs as ``python -m operator_cli.keyboard``.
"""

from __future__ import annotations

import argparse
import sys

from operator_cli.keyboard.bindings import (
    DEFAULT_STEP_LEVEL,
    LINEAR_STEP_INCREMENT_M,
    MAX_STEP_LEVEL,
    MIN_STEP_LEVEL,
)
from operator_cli.keyboard.core import SOURCE, OperatorCore
from operator_cli.keyboard.shell import OperatorShell
from operator_cli.keyboard.terminal import is_terminal
from services.common.bus import ZenohBus
from services.common.errors import BusError
from services.common.zenoh_config import add_zenoh_arguments

DESCRIPTION = (
    "Steer the robot from the keyboard: i j k l / arrows move the target, u o turn, +/- step "
    "size, space stops, q quits. Needs a terminal; sends heartbeats while it runs."
)

EXIT_NOT_A_TERMINAL = 2


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The operator's flags: the step size to start with, and the zenoh flags."""
    parser.add_argument(
        "--step-level",
        type=int,
        default=DEFAULT_STEP_LEVEL,
        choices=range(MIN_STEP_LEVEL, MAX_STEP_LEVEL + 1),
        metavar=f"{MIN_STEP_LEVEL}..{MAX_STEP_LEVEL}",
        help=f"initial step size in units of {LINEAR_STEP_INCREMENT_M} m / 0.1 rad "
        f"(default {DEFAULT_STEP_LEVEL})",
    )
    add_zenoh_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Run the operator until q / Ctrl-C (0), a signal (128+signal); 2 without a terminal."""
    for stream in (sys.stdin, sys.stdout):
        if not is_terminal(_fileno(stream)):
            name = "stdin" if stream is sys.stdin else "stdout"
            print(
                f"railstep operator: {name} is not a terminal; run it in an interactive "
                "terminal (the keys are read from stdin, the status screen drawn on stdout)",
                file=sys.stderr,
            )
            return EXIT_NOT_A_TERMINAL
    print("railstep operator: opening the zenoh session...", file=sys.stderr, flush=True)
    try:
        bus = ZenohBus.from_args(args)
    except KeyboardInterrupt:  # Ctrl-C while a client waits for its router
        return 130
    except BusError as error:
        print(f"railstep operator: {error}", file=sys.stderr)
        return 1
    with bus:
        core = OperatorCore(source=SOURCE, step_level=args.step_level)
        return OperatorShell(bus, core, sys.stdin.fileno(), sys.stdout.fileno()).run()


def _fileno(stream: object) -> int:
    try:
        return stream.fileno()  # type: ignore[attr-defined]
    except (AttributeError, OSError, ValueError):
        return -1


def main(argv: list[str] | None = None) -> int:
    """``python -m operator_cli.keyboard``: the same as ``railstep operator``."""
    parser = argparse.ArgumentParser(prog="railstep operator", description=DESCRIPTION)
    add_arguments(parser)
    return run(parser.parse_args(argv))
