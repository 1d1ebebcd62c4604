"""``railstep log info|recover|export|plot``: the shell over the log tools' pure parts.

Bad input (a missing file, one that is not MCAP, an unknown topic) exits with status 2 and one
line on stderr, never a traceback. A file not closed cleanly is read up to its last complete
chunk, with a note on stderr saying so.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from operator_cli.log_tools.reading import EXIT_BAD_INPUT, LogToolError, Reading
from services.common.cli import run_standalone
from services.common.errors import RecordingError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``info``, ``recover``, ``export`` and ``plot`` actions and their arguments to
    ``parser``."""
    sub = parser.add_subparsers(dest="log_command", required=True, metavar="ACTION")
    info = sub.add_parser("info", help="duration, topics with counts and rates, closed cleanly?")
    info.add_argument("recording", type=Path, metavar="RUN.mcap")
    recover = sub.add_parser("recover", help="rewrite a file cut short into a valid indexed one")
    recover.add_argument("recording", type=Path, metavar="RUN.mcap")
    recover.add_argument("-o", "--output", type=Path, required=True, metavar="FIXED.mcap")
    export = sub.add_parser("export", help="one topic as CSV, nested fields as columns")
    export.add_argument("recording", type=Path, metavar="RUN.mcap")
    export.add_argument("--topic", required=True, help="e.g. railstep/robot/state")
    export.add_argument("--csv", required=True, metavar="OUT.csv", help="'-' for stdout")
    plot = sub.add_parser("plot", help="top view PNG: planned vs measured feet, COM, target")
    plot.add_argument("recording", type=Path, metavar="RUN.mcap")
    plot.add_argument("-o", "--output", type=Path, required=True, metavar="OUT.png")


def _note(reading: Reading) -> None:
    note = reading.truncation_note()
    if note is not None:
        print(note, file=sys.stderr)


def _info(args: argparse.Namespace) -> int:
    from operator_cli.log_tools.info import format_info, recording_info

    print(format_info(recording_info(args.recording)))
    return 0


def _recover(args: argparse.Namespace) -> int:
    from services.common.mcap_recover import recover

    result = recover(args.recording, args.output)
    how = (
        "the input was complete"
        if result.complete_input
        else f"the input stopped after its last complete chunk ({result.stopped_by or 'end'})"
    )
    print(
        f"wrote {args.output}: {result.messages} messages on {result.channels} channels, "
        f"{result.schemas} schemas; {how}"
    )
    return 0


def _export(args: argparse.Namespace) -> int:
    from operator_cli.log_tools.export import export_csv

    rows, reading = export_csv(args.recording, args.topic, args.csv)
    _note(reading)
    if args.csv != "-":
        print(f"wrote {args.csv}: {rows} rows of {args.topic}")
    return 0


def _plot(args: argparse.Namespace) -> int:
    from operator_cli.log_tools.plot import plot_recording

    run, reading = plot_recording(args.recording, args.output)
    _note(reading)
    print(
        f"wrote {args.output}: {len(run.planned)} planned steps, "
        f"{len(run.footprints)} measured footprints"
    )
    return 0


ACTIONS = {"info": _info, "recover": _recover, "export": _export, "plot": _plot}


def run(args: argparse.Namespace) -> int:
    """Run the chosen log action; exit status 0, or 2 with one line on stderr on bad input."""
    try:
        return ACTIONS[args.log_command](args)
    except (RecordingError, LogToolError) as error:
        print(f"railstep log {args.log_command}: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``railstep log``: parse ``argv`` and run; returns the exit status."""
    return run_standalone("railstep log", __doc__, add_arguments, run, argv)


if __name__ == "__main__":
    sys.exit(main())
