"""Command-line conventions every railstep command shares: log verbosity and help text.

Every subcommand takes ``-v/--verbose`` (debug logging) and ``-q/--quiet`` (warnings and
errors only); without either, ``RAILSTEP_LOG_LEVEL`` (debug, info, warning, error, critical)
sets the level, and info is the default. Every ``--help`` shows each option's default.
"""

from __future__ import annotations

import argparse
import copy
import logging
import math
import os
from collections.abc import Callable
from typing import TypeVar

from schemas.errors import RailstepError

LOG_LEVEL_ENV = "RAILSTEP_LOG_LEVEL"
_Number = TypeVar("_Number", int, float)
LOG_LEVELS = {
    "debug": logging.DEBUG,
    "info": logging.INFO,
    "warning": logging.WARNING,
    "error": logging.ERROR,
    "critical": logging.CRITICAL,
}


def railstep_version() -> str:
    """The installed railstep package's version, or 'unknown' when run from a bare tree."""
    # Imported here: importlib.metadata costs every service ~0.15-0.3 s of start-up at load
    # 10 (each restart after a kill), and only --version, the api's docs and the recorder's
    # run metadata ask for the version.
    from importlib import metadata as package_metadata

    try:
        return package_metadata.version("railstep")
    except package_metadata.PackageNotFoundError:
        return "unknown"


class VersionAction(argparse.Action):
    """``--version``: print ``railstep <version>`` and exit; the version is looked up only
    then (see railstep_version)."""

    def __init__(self, option_strings: list[str], dest: str = argparse.SUPPRESS, **kwargs) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser: argparse.ArgumentParser, *_args: object, **_kwargs: object) -> None:
        print(f"railstep {railstep_version()}")
        parser.exit()


def level_name(level: int) -> str:
    """``logging.DEBUG`` -> ``"debug"``: the RAILSTEP_LOG_LEVEL spelling of a level."""
    return logging.getLevelName(level).lower()


class LogLevelError(RailstepError, ValueError):
    """RAILSTEP_LOG_LEVEL names no log level; ``value`` is what it held."""

    def __init__(self, value: str) -> None:
        self.value = value
        super().__init__(
            f"{LOG_LEVEL_ENV}={value!r} is not a log level: use one of {', '.join(LOG_LEVELS)}"
        )


class DefaultsHelpFormatter(argparse.HelpFormatter):
    """Appends ``(default: X)`` to every option's help that does not state its default, and
    gives an option with no help text a line for its default."""

    def _format_action(self, action: argparse.Action) -> str:
        if not action.help and self._shows_default(action):
            action = copy.copy(action)
            action.help = "(default: %(default)s)"
        return super()._format_action(action)

    @staticmethod
    def _shows_default(action: argparse.Action) -> bool:
        return bool(action.option_strings) and action.default not in (
            None,
            False,
            argparse.SUPPRESS,
        )

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if not self._shows_default(action) or "default" in text:
            return text
        return f"{text} (default: %(default)s)".strip()


def add_logging_arguments(parser: argparse.ArgumentParser) -> None:
    """``-v/--verbose`` and ``-q/--quiet``, mutually exclusive."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    group.add_argument(
        "-q", "--quiet", action="store_true", help="warnings and errors only, no progress"
    )


def logging_parent() -> argparse.ArgumentParser:
    """A parent parser holding the logging flags, for ``parents=[...]``."""
    parent = argparse.ArgumentParser(add_help=False)
    add_logging_arguments(parent)
    return parent


def log_level(args: argparse.Namespace, environ: dict[str, str] | None = None) -> int:
    """The logging level the flags ask for; else ``RAILSTEP_LOG_LEVEL``; else INFO.

    Raises LogLevelError if the variable names no level."""
    if getattr(args, "verbose", False):
        return logging.DEBUG
    if getattr(args, "quiet", False):
        return logging.WARNING
    value = (os.environ if environ is None else environ).get(LOG_LEVEL_ENV, "").strip()
    if not value:
        return logging.INFO
    try:
        return LOG_LEVELS[value.lower()]
    except KeyError:
        raise LogLevelError(value) from None


def command_parser(prog: str, description: str | None) -> argparse.ArgumentParser:
    """A parser for a standalone entry point (``python -m services.x``): the shared logging
    flags and defaults in its help, as under ``railstep``."""
    parser = argparse.ArgumentParser(
        prog=prog, description=description, formatter_class=DefaultsHelpFormatter
    )
    add_logging_arguments(parser)
    return parser


def _parsed(text: str, parse: Callable[[str], _Number], what: str) -> _Number:
    """``parse(text)``, or an argparse error saying ``text`` is not a ``what``."""
    try:
        return parse(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a {what}") from None


def port_number(text: str) -> int:
    """A TCP port number in 0..65535 (argparse type); what 0 means is the caller's."""
    port = _parsed(text, int, "port number")
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"port {port} is not in 0..65535")
    return port


def positive_number(text: str) -> float:
    """A finite number > 0 (argparse type), in the unit the option names."""
    value = _parsed(text, float, "number")
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def non_negative_number(text: str) -> float:
    """A finite number >= 0 (argparse type), in the unit the option names."""
    value = _parsed(text, float, "number")
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text}")
    return value


def run_standalone(
    prog: str,
    description: str | None,
    add_arguments: Callable[[argparse.ArgumentParser], None],
    run: Callable[[argparse.Namespace], int],
    argv: list[str] | None,
) -> int:
    """A standalone entry point's ``main``: parse ``argv`` (default: the command line) with
    ``command_parser(prog, description)`` and ``add_arguments``, then ``run``; its exit
    status."""
    parser = command_parser(prog, description)
    add_arguments(parser)
    return run(parser.parse_args(argv))
