"""The `railstep` command: one entry point, one module per subcommand."""

from __future__ import annotations

import argparse
import importlib
import sys

# name -> module; each module has `add_arguments(parser)` and `run(args) -> int`.
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "plan": ("operator_cli.plan_cmd", "plan footstep milestones for a scenario (JSON to stdout)"),
    "figures": ("operator_cli.figures_cmd", "reproduce the paper's Fig. 9, 11, 13/14 as PNG"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="railstep", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (module_name, help_text) in SUBCOMMANDS.items():
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=help_text, description=help_text)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args._run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
