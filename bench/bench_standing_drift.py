"""Standing drift: walk to a turned target on the PyBullet robot, then stand and measure how fast
the soles turn and slide with no target change and no step.

The service cores in lockstep (robot core, pattern generator node, navigator node, as over
Zenoh; tests/lockstep.py), PyBullet DIRECT, unpaced. The walk ends once the robot has stood
`SETTLED_S` s; from then on every sole's yaw (deg) and position (mm) change is taken over
consecutive windows and reported per minute, worst window and sole. Goal (issue 17): below
0.05 deg/min and 0.2 mm/min over 10 minutes at any heading.

    .venv/bin/python -m bench.bench_standing_drift [--minutes 10] [--window 60] [--no-anchor]

`make bench` runs 2 minutes per heading, with the feet's friction anchors (the fix) and without
(the creep the robot had).
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from schemas import Target

#: The robot counts as settled after its walk once it has stood this long (s of robot time).
SETTLED_S = 2.0
#: Walks (robot-frame target x, y in m, heading in deg) before standing: the issue's -50 and
#: +69 deg, straight ahead, a half turn and a sharp right turn.
WALKS: dict[str, tuple[float, float, float]] = {
    "-50 deg": (0.2, -0.1, -50.0),
    "+69 deg": (0.2, 0.15, 69.0),
    "0 deg": (0.3, 0.0, 0.0),
    "180 deg": (0.0, 0.0, 180.0),
    "-120 deg": (0.1, -0.1, -120.0),
}


@dataclass(frozen=True)
class StandingDrift:
    """Drift of a robot standing after a walk. Rates are per minute of robot time, the worst
    over windows of `window` s and over both soles; totals are over the whole standing time."""

    heading_deg: float  # the walk's target heading
    minutes: float  # standing time measured (robot time)
    window: float  # s
    yaw_rate: float  # deg/min, worst window
    position_rate: float  # mm/min, worst window
    total_yaw: float  # deg, largest |yaw change| of a sole from the start of standing
    total_position: float  # mm, largest sole displacement from the start of standing
    steps_while_standing: int  # steps the pattern generator started after the walk
    fallen: bool
    wall: float  # s of wall time for the standing part
    windows: tuple[tuple[float, float], ...] = ()  # per window: yaw (deg/min), position (mm/min)


def _sole_changes(a: tuple, b: tuple) -> tuple[float, float]:
    """|yaw change| (deg) and displacement (mm) between two sole poses (x, y, z, yaw)."""
    dyaw = abs(math.degrees(math.remainder(b[3] - a[3], math.tau)))
    return dyaw, 1e3 * math.hypot(b[0] - a[0], b[1] - a[1])


def standing_drift(
    x: float,
    y: float,
    heading_deg: float,
    minutes: float,
    window: float = 60.0,
    friction_anchor: bool = True,
    walk_timeout: float = 30.0,
    on_window: Callable[[float, float, float], None] | None = None,
    backend_options: dict[str, Any] | None = None,
) -> StandingDrift:
    """Walk to the robot-frame target (x, y in m, heading in deg) from the canonical stance,
    stand `minutes` minutes of robot time, and measure the soles' drift over `window` s windows.
    friction_anchor: passed to the PyBullet backend (False: the creep before the fix).
    on_window(t, yaw rate, position rate): called after each window (robot time s, deg/min,
    mm/min; worst sole). backend_options: more PyBulletBackend keyword arguments (e.g. its
    LEGACY_SOLVER settings)."""
    from robot_sim.pybullet_backend import PyBulletBackend
    from tests.lockstep import Lockstep

    backend = PyBulletBackend(friction_anchor=friction_anchor, **(backend_options or {}))
    try:
        stack = Lockstep(backend)
        state = stack.tick()
        theta = math.radians(heading_deg)
        stack.send_target(Target(t=stack.t, x=x, y=y, theta=theta, frame="robot", source="bench"))
        stood_since = None
        while stack.t < walk_timeout and not state.fallen:
            state = stack.tick()
            if state.walking:
                stood_since = None
            elif stood_since is None:
                stood_since = state.t
            elif state.t - stood_since >= SETTLED_S and stack.pgn.pg.steps_started > 0:
                break
        else:
            raise RuntimeError(f"the walk to {heading_deg} deg did not end standing")
        steps0 = stack.pgn.pg.steps_started
        start = prev = (state.left_foot, state.right_foot)
        total_yaw = total_position = 0.0
        windows: list[tuple[float, float]] = []
        t0 = time.perf_counter()
        for _ in range(max(1, round(minutes * 60.0 / window))):
            state = stack.run(window)
            now = (state.left_foot, state.right_foot)
            yaw_rate = position_rate = 0.0
            for a, b, s in zip(prev, now, start, strict=True):
                dyaw, dpos = _sole_changes(a, b)
                yaw_rate = max(yaw_rate, dyaw * 60.0 / window)
                position_rate = max(position_rate, dpos * 60.0 / window)
                tyaw, tpos = _sole_changes(s, b)
                total_yaw, total_position = max(total_yaw, tyaw), max(total_position, tpos)
            windows.append((yaw_rate, position_rate))
            if on_window is not None:
                on_window(state.t, yaw_rate, position_rate)
            prev = now
            if state.fallen:
                break
        return StandingDrift(
            heading_deg=heading_deg,
            minutes=minutes,
            window=window,
            yaw_rate=max(w[0] for w in windows),
            position_rate=max(w[1] for w in windows),
            total_yaw=total_yaw,
            total_position=total_position,
            steps_while_standing=stack.pgn.pg.steps_started - steps0,
            fallen=state.fallen,
            wall=time.perf_counter() - t0,
            windows=tuple(windows),
        )
    finally:
        backend.close()


def report(d: StandingDrift, label: str) -> str:
    """One line of figures for `d`."""
    return (
        f"{label:10s} {d.heading_deg:+7.1f} deg: yaw {d.yaw_rate:7.4f} deg/min, position "
        f"{d.position_rate:7.4f} mm/min (worst {d.window:.0f} s window); after {d.minutes:g} min "
        f"{d.total_yaw:.3f} deg, {d.total_position:.3f} mm; steps {d.steps_while_standing}, "
        f"fallen {d.fallen}; {d.minutes * 60.0 / d.wall:.1f}x real time"
    )


def _print_window(t: float, yaw_rate: float, position_rate: float) -> None:
    print(f"  t {t:7.1f} s: yaw {yaw_rate:.4f} deg/min, position {position_rate:.4f} mm/min",
          flush=True)  # fmt: skip


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m bench.bench_standing_drift", description=__doc__)
    ap.add_argument("--minutes", type=float, default=2.0, help="standing time (robot minutes)")
    ap.add_argument("--window", type=float, default=60.0, help="s per rate window")
    ap.add_argument("--walk", choices=list(WALKS), action="append", help="default: all")
    ap.add_argument("--verbose", action="store_true", help="print every window's rates")
    ap.add_argument(
        "--anchor",
        choices=("both", "on", "off"),
        default="both",
        help="feet friction anchors: the fix (on), before it (off), or both",
    )
    args = ap.parse_args(argv)
    anchors = {"both": (False, True), "on": (True,), "off": (False,)}[args.anchor]
    print(f"goal: < 0.05 deg/min and < 0.2 mm/min; {args.minutes:g} min standing per walk")
    for name in args.walk or list(WALKS):
        x, y, heading = WALKS[name]
        for anchor in anchors:
            d = standing_drift(x, y, heading, args.minutes, args.window, friction_anchor=anchor,
                               on_window=_print_window if args.verbose else None)  # fmt: skip
            print(report(d, "anchored" if anchor else "no anchor"), flush=True)


if __name__ == "__main__":
    main()
