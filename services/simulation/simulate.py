"""Simulate without Zenoh: walk a hand-made plan or a navigator target and print a summary.

    python -m services.simulation.simulate --plan straight --steps 20 --stride 0.05
    python -m services.simulation.simulate --target 0.5 0.3 1.0 [--gui] [--backend kinematic]

`add_arguments(parser)` / `run(args)` follow the railstep CLI's subcommand convention.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

from planar import Pose2
from services.simulation import plans
from services.simulation.walk import (
    WalkResult,
    footstep_source,
    measured_stance,
    navigator_source,
    walk,
)

PLANS = ("straight", "backwards", "sideways", "turn", "pivot")


def _plan(name: str, steps: int, stride: float) -> list:
    """The hand-made plan `name` from the canonical stance at the origin."""
    start = plans.canonical(Pose2(0.0, 0.0, 0.0))
    if name == "straight":
        return plans.straight(start, steps, stride)
    if name == "backwards":
        return plans.straight(start, steps, -abs(stride))
    if name == "sideways":
        return plans.sideways(start, max(1, steps // 2), stride)
    if name == "turn":
        return plans.turn_in_place(start, math.pi, 0.3)
    return plans.pivot_turn(start, math.pi / 2, 3, "left")


def _navigator(target: Pose2):  # type: ignore[no-untyped-def]
    """A milestone source walking to `target` (world COM pose) with the robot's navigator."""
    from services.navigator.planner import Navigator
    from services.navigator.robot_params import robot_navigator_params

    nav = Navigator(robot_navigator_params())
    nav.set_target(target)
    return navigator_source(nav)


def summary(result: WalkResult, wall: float) -> str:
    """Four lines on `result`: falls and steps, speed (wall s), landing errors, final body."""
    final = measured_stance(result.final)
    body = plans.body_of(final)
    errs = [td.position_error for td in result.touchdowns] or [float("nan")]
    yaws = [abs(td.error[2]) for td in result.touchdowns] or [float("nan")]
    return "\n".join([
        f"fallen: {result.fallen}   steps: {len(result.footsteps)}   touchdowns: "
        f"{len(result.touchdowns)}   IK failures: {result.ik_failures}",
        f"sim {result.sim_time:.2f} s in {wall:.2f} s wall ({result.sim_time / wall:.1f}x)",
        f"worst touchdown error: {1e3 * max(errs):.2f} mm, {math.degrees(max(yaws)):.2f} deg",
        f"final body: x {body.x:.4f} m  y {body.y:.4f} m  yaw {math.degrees(body.theta):.2f} deg",
    ])  # fmt: skip


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """The options: a plan or a target, the backend, a time limit, a figure."""
    ap.add_argument("--plan", choices=PLANS, default="straight", help="hand-made footsteps")
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--stride", type=float, default=0.05, help="m")
    ap.add_argument(
        "--target",
        type=float,
        nargs=3,
        metavar=("X", "Y", "THETA"),
        help="walk to this COM pose (m, m, rad) with the navigator instead of a plan",
    )
    ap.add_argument("--backend", choices=("pybullet", "kinematic"), default="pybullet")
    ap.add_argument("--gui", action="store_true")
    ap.add_argument("--max-time", type=float, default=120.0, help="s of simulated time")
    ap.add_argument("--plot", metavar="PNG", help="write a figure of the walk here")


def run(args: argparse.Namespace) -> int:
    """Walk, print the summary; exit status 1 if the robot fell."""
    from robot_sim.registry import make_backend

    kwargs = {"gui": True} if args.gui and args.backend == "pybullet" else {}
    backend = make_backend(args.backend, **kwargs)
    if args.target is not None:
        source = _navigator(Pose2(*args.target))
    else:
        source = footstep_source(_plan(args.plan, args.steps, args.stride))
    try:
        t0 = time.perf_counter()
        result = walk(
            backend, source, start=plans.canonical(Pose2(0.0, 0.0, 0.0)), max_time=args.max_time
        )
        wall = time.perf_counter() - t0
    finally:
        backend.close()
    print(summary(result, wall))
    if args.plot:
        from services.simulation.plot import plot_walk

        print(f"figure: {plot_walk(result, args.plot)}")
    return 1 if result.fallen else 0


def main(argv: list[str] | None = None) -> int:
    """`python -m services.simulation.simulate`: parse `argv`, walk; the exit status."""
    ap = argparse.ArgumentParser(prog="python -m services.simulation.simulate",
                                 description=__doc__)  # fmt: skip
    add_arguments(ap)
    return run(ap.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
