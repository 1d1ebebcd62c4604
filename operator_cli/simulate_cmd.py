"""`railstep simulate SCENARIO.json --out RUN.mcap`: navigator -> pattern generator -> PyBullet
in one process, as fast as the machine allows (or in real time), recorded to MCAP."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from operator_cli.scenario_io import ScenarioInputError, load_scenario
from robot_sim.registry import make_backend
from services.common.mcap_log import McapLogWriter
from services.navigator.errors import NavigatorError
from services.navigator.params import LandingArea
from services.navigator.planner import Navigator
from services.navigator.robot_params import robot_navigator_params
from services.navigator.scenario import planned_scenario
from services.simulation.run import mcap_recorder, simulate
from services.simulation.summary import format_summary


def beyond_reach(area: LandingArea | None, reach: LandingArea) -> str | None:
    """The faces of `area` outside the robot's own (None when it fits)."""
    if area is None:
        return "(unbounded)"
    faces = [
        f"{name} {bounds}" for name, bounds, limit in (
            ("x", area.x, reach.x), ("y", area.y, reach.y), ("theta", area.theta, reach.theta))
        if bounds[0] < limit[0] - 1e-9 or bounds[1] > limit[1] + 1e-9
    ]  # fmt: skip
    return ", ".join(faces) or None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``railstep simulate``'s arguments (scenario, output MCAP, summary, GUI, pacing, max
    simulated time in s) to ``parser``."""
    parser.add_argument(
        "scenario",
        help="scenario JSON (the format of `railstep plan`; params "
        "may omit p_fc / landing_area / foot: the robot's own)",
    )
    parser.add_argument("--out", required=True, type=Path, help="MCAP file to write")
    parser.add_argument("--summary", type=Path, help="also write the summary here as JSON")
    parser.add_argument("--gui", action="store_true", help="PyBullet window (needs a display)")
    parser.add_argument("--realtime", action="store_true", help="pace to the wall clock")
    parser.add_argument("--max-time", type=float, default=300.0, help="s of simulated time")


def run(args: argparse.Namespace) -> int:
    """Simulate the scenario in PyBullet, record it to ``--out`` and print the summary; exit status
    0, 1 if the robot fell, 2 on bad input or an unwritable output."""
    robot = robot_navigator_params()
    try:
        scenario = planned_scenario(load_scenario(args.scenario), robot)
        Navigator(scenario.params)  # refuse bad parameters before starting the physics
    except (ScenarioInputError, NavigatorError) as error:
        print(f"railstep simulate: {error}", file=sys.stderr)
        return 2
    if (beyond := beyond_reach(scenario.params.landing_area, robot.landing_area)) is not None:
        print(
            f"railstep simulate: warning: the scenario's landing area {beyond} reaches past the "
            f"robot's legs ({robot.landing_area}); such steps may throw it",
            file=sys.stderr,
        )
    try:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        writer = McapLogWriter(args.out)
    except OSError as error:
        print(f"railstep simulate: cannot write {args.out}: {error}", file=sys.stderr)
        return 2
    backend = make_backend("pybullet", gui=args.gui)
    try:
        with writer:
            summary = simulate(
                scenario,
                backend,
                record=mcap_recorder(writer),
                realtime=args.realtime,
                max_time=args.max_time,
            )
    finally:
        backend.close()
    print(format_summary(summary))
    if args.summary:
        args.summary.write_text(json.dumps(summary, indent=1))
    return 1 if summary["falls"] else 0
