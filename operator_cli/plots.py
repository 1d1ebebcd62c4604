"""Top views of plans: foot rectangles numbered by step, COM milestones and path, targets."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: CI has no display
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

from planar import Pose2  # noqa: E402
from services.navigator.milestone import Milestone  # noqa: E402
from services.navigator.scenario import PlannedScenario  # noqa: E402

FOOT_COLOURS = {"left": "tab:blue", "right": "tab:red"}
DEFAULT_FOOT = (0.10, 0.065)


def foot_corners(pose: Pose2, length: float, width: float) -> list[tuple[float, float]]:
    """Corners (x, y) m, world, of a length x width (m) sole centred on ``pose``,
    counter-clockwise."""
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    half = (
        (length / 2, width / 2),
        (-length / 2, width / 2),
        (-length / 2, -width / 2),
        (length / 2, -width / 2),
    )
    return [(pose.x + c * x - s * y, pose.y + s * x + c * y) for x, y in half]


def draw_plan(ax, scenario: PlannedScenario, steps: Sequence[tuple[int, Milestone]]) -> None:
    """Draw the start stance, the planned footprints and the COM path of ``steps`` on ``ax`` (world
    frame, m)."""
    foot = scenario.params.foot
    length, width = (foot.length, foot.width) if foot else DEFAULT_FOOT
    for side in ("left", "right"):
        ax.add_patch(
            Polygon(
                foot_corners(scenario.initial.foot(side), length, width),
                closed=True,
                fill=False,
                ls="--",
                ec=FOOT_COLOURS[side],
            )
        )
    for i, m in steps:
        if m.swing is None:
            continue
        pose = m.stance.foot(m.swing)
        ax.add_patch(
            Polygon(
                foot_corners(pose, length, width),
                closed=True,
                alpha=0.25,
                fc=FOOT_COLOURS[m.swing],
                ec="red" if not m.feasible else "k",
            )
        )
        ax.annotate(str(i), (pose.x, pose.y), ha="center", va="center", fontsize=7)
    start = scenario.initial
    com = [((start.left.x + start.right.x) / 2, (start.left.y + start.right.y) / 2)]
    com += [(m.com.x, m.com.y) for _, m in steps]
    ax.plot(*zip(*com, strict=True), "k.-", lw=1, ms=4, label="COM milestones")
    for target in dict.fromkeys(scenario.targets):
        ax.plot(target.x, target.y, "g*", ms=10)
        ax.arrow(
            target.x,
            target.y,
            0.04 * math.cos(target.theta),
            0.04 * math.sin(target.theta),
            color="g",
            width=0.002,
        )
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.margins(0.15)
    ax.grid(True, lw=0.3)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def plot_scenario(
    path: Path,
    title: str,
    scenario: PlannedScenario,
    plans: Mapping[str, Sequence[tuple[int, Milestone]]],
) -> None:
    """Write a PNG at ``path``: ``scenario``'s obstacles-free plane with each named plan drawn on
    it."""
    fig, axes = plt.subplots(1, len(plans), figsize=(5 * len(plans), 4.6))
    for ax, (method, steps) in zip(axes, plans.items(), strict=True):
        draw_plan(ax, scenario, steps)
        ax.set_title(method)
    fig.suptitle(title + "  (blue: left, red: right, numbers: step i, red edge: left the area)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
