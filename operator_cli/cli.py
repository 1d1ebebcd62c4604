"""The `railstep` command: one entry point, one module per subcommand, imported on demand.

Every subcommand takes `-v/--verbose` and `-q/--quiet` (else RAILSTEP_LOG_LEVEL sets the log
level) and shows its defaults in `--help`; `railstep --version` prints the version.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys

from services.common.cli import (
    DefaultsHelpFormatter,
    LogLevelError,
    VersionAction,
    log_level,
    logging_parent,
)
from services.supervisor.spare import wait_if_spare

# name -> (module, help); each module has `add_arguments(parser)` and `run(args) -> int`.
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "plan": ("operator_cli.plan_cmd", "plan footstep milestones for a scenario (JSON to stdout)"),
    "figures": ("operator_cli.figures_cmd", "reproduce the paper's Fig. 9, 11, 13/14 as PNG"),
    "simulate": ("operator_cli.simulate_cmd", "walk a scenario in PyBullet in one process"),
    "up": ("operator_cli.up_cmd", "start the whole stack locally (router and every service)"),
    "navigator": ("services.navigator.service", "the navigator service (Zenoh)"),
    "pattern-generator": ("services.pattern_generator.service", "the pattern generator service"),
    "robot": ("services.robot.service", "the simulated robot service (PyBullet)"),
    "api": ("services.api.service", "the REST control endpoint"),
    "recorder": ("services.recorder.service", "record railstep/** into MCAP files"),
    "foxglove": (
        "services.foxglove_bridge.service",
        "serve the live scene to Foxglove, take its steering",
    ),
    "operator": (
        "operator_cli.keyboard.command",
        "steer the robot: hold keys to walk, or a joystick (--joystick)",
    ),
    "log": ("operator_cli.log_tools.log_cmd", "inspect, recover, export and plot MCAP logs"),
    "replay": ("operator_cli.log_tools.replay_cmd", "replay an MCAP log onto the bus"),
}


def build_parser(command: str | None) -> argparse.ArgumentParser:
    """The full parser, with the arguments of `command` only (the others stay unimported)."""
    parser = argparse.ArgumentParser(
        prog="railstep",
        description="Real-time humanoid steering (Kobayashi & Sugihara).",
        formatter_class=DefaultsHelpFormatter,
    )
    parser.add_argument("--version", action=VersionAction, help="print the version and exit")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    common = logging_parent()
    for name, (module_name, help_text) in SUBCOMMANDS.items():
        p = sub.add_parser(
            name,
            help=help_text,
            description=help_text,
            parents=[common],
            formatter_class=DefaultsHelpFormatter,
        )
        if name == command:
            module = importlib.import_module(module_name)
            module.add_arguments(p)
            p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``railstep``: dispatch ``argv`` to its subcommand; returns the exit status
    (2 for a bad log level, 130 on Ctrl-C)."""
    argv = sys.argv[1:] if argv is None else argv
    command = next((a for a in argv if not a.startswith("-")), None)
    args = build_parser(command if command in SUBCOMMANDS else None).parse_args(argv)
    try:
        level = log_level(args)
    except LogLevelError as error:
        print(f"railstep {args.command}: {error}", file=sys.stderr)
        return 2
    logging.basicConfig(level=level, stream=sys.stderr)  # services reconfigure with their name
    if not wait_if_spare(args.command):  # `railstep up`'s warm spare of a service, no longer needed
        return 0
    try:
        return int(args._run(args) or 0)
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # `railstep plan ... | head`: the reader left, not an error of ours
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - silences the flush at exit
        return 0


if __name__ == "__main__":
    sys.exit(main())
