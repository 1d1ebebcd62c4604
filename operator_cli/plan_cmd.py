"""`railstep plan SCENARIO.json`: the navigator's milestones for a scenario, one JSON document."""

from __future__ import annotations

import argparse
import json
import sys

from operator_cli.scenario_io import ScenarioInputError, load_scenario
from services.navigator.errors import NavigatorError
from services.navigator.planner import METHODS, plan
from services.navigator.scenario import planned_scenario
from services.navigator.serialize import plan_document


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``railstep plan``'s arguments (scenario file, method, indent) to ``parser``."""
    parser.add_argument("scenario", help="scenario JSON file ('-' for standard input)")
    parser.add_argument("--method", choices=METHODS, default="self-consistent")
    parser.add_argument("--indent", type=int, default=None, help="pretty-print with this indent")


def run(args: argparse.Namespace) -> int:
    """Plan the scenario and print its milestones as one JSON document on stdout; exit status 0,
    or 2 with one line on stderr for a bad scenario."""
    try:
        scenario = planned_scenario(load_scenario(args.scenario))
        steps = plan(
            scenario.params, scenario.initial, scenario.targets, scenario.steps, args.method
        )
    except (ScenarioInputError, NavigatorError) as error:
        print(f"railstep plan: {error}", file=sys.stderr)
        return 2
    json.dump(plan_document(args.method, steps), sys.stdout, indent=args.indent, allow_nan=False)
    sys.stdout.write("\n")
    return 0
