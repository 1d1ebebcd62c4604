"""`railstep figures`: the paper's Fig. 9, 11 and 13/14 for the three methods, and the table."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from operator_cli.plots import plot_scenario
from services.navigator.outcome import plan_outcome
from services.navigator.paper import paper_scenario
from services.navigator.planner import METHODS, plan

# (file stem, scenario, proposed method unbounded, steps shown, title). The baselines never
# look at the area; it only says whether their steps left it.
FIGURES = (
    ("fig9_upper", "fig9_upper", True, 4, "Fig. 9 upper: pivot turn to [0 0], pi/2"),
    ("fig9_lower", "fig9_lower", True, 4, "Fig. 9 lower: same, feet staggered"),
    ("fig11", "fig11", True, 4, "Fig. 11: rightward and forward walk"),
    ("fig9_upper_area", "fig9_upper", False, 6, "Fig. 9 upper, proposed method in the area"),
    ("fig9_lower_area", "fig9_lower", False, 6, "Fig. 9 lower, proposed method in the area"),
    ("fig11_area", "fig11", False, 6, "Fig. 11, proposed method in the robot-sized area"),
    ("fig13", "fig13", False, 16, "Fig. 13/14: three target updates, robot-sized area"),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``railstep figures``'s ``--out`` directory argument to ``parser``."""
    parser.add_argument("--out", type=Path, default=Path("out"), help="directory for the PNGs")


def run(args: argparse.Namespace) -> int:
    """Plan each paper figure with the three methods, write its PNG under ``--out`` and print the
    outcome table; exit status 0, or 2 if the directory cannot be created."""
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        print(f"railstep figures: cannot create {args.out}: {error}", file=sys.stderr)
        return 2
    rows = []
    for stem, name, unbounded, steps, title in FIGURES:
        scenario = paper_scenario(name)
        proposed = paper_scenario(name, unbounded=unbounded)
        plans = {
            m: plan(
                (proposed if m == "self-consistent" else scenario).params,
                scenario.initial,
                scenario.targets,
                steps,
                m,
            )
            for m in METHODS
        }
        path = args.out / f"{stem}.png"
        plot_scenario(path, title, scenario, plans)
        outcomes = {
            m: plan_outcome(scenario.params, scenario.targets, p).describe(steps)
            for m, p in plans.items()
        }
        rows.append((stem, outcomes))
        print(f"wrote {path}", file=sys.stderr)
    print(format_table(rows))
    return 0


def format_table(rows: list[tuple[str, dict[str, str]]]) -> str:
    """The outcome table as aligned text: one row per figure stem, one column per method."""
    header = ["scenario", *METHODS]
    table = [header] + [[stem, *(cells[m] for m in METHODS)] for stem, cells in rows]
    widths = [max(len(row[k]) for row in table) for k in range(len(header))]
    lines = [
        " | ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)) for row in table
    ]
    lines.insert(1, "-+-".join("-" * w for w in widths))
    return "\n".join(lines)
