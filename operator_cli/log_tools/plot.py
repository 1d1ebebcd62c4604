"""``railstep log plot``: a top view of a run: planned vs measured feet, COM, targets, rail.

Planned: each milestone's soles (dashed outlines, last plan per step index), COM path and the
virtual rail (straight COM path from where a target was first planned for to that target).
Measured: the soles where they touched the ground (filled, one per new touchdown pose) and the
whole-body COM from the base pose and joint angles (the base point when no joint state came
yet). Targets: every distinct milestone target and world-frame Target, with its heading.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from operator_cli.log_tools.reading import LogToolError, Reading
from robot_sim.model import sole_corners
from schemas.errors import MessageError
from schemas.keys import JOINT_STATE_KEY, MILESTONE_KEY, ROBOT_STATE_KEY, TARGET_KEY
from schemas.messages import JointState, Milestone, RobotState, Target
from schemas.registry import decode
from services.recorder.foxglove import measured_com

if TYPE_CHECKING:
    from matplotlib.axes import Axes

TOUCHDOWN_MOVE_M = 0.01  # a contact pose this far from the last drawn one is a new footprint


@dataclass
class RunTrace:
    """What the plot shows, gathered from a recording (m, rad, world frame)."""

    planned: dict[int, Milestone] = field(default_factory=dict)
    footprints: list[tuple[str, tuple[float, float, float]]] = field(default_factory=list)
    com: list[tuple[float, float]] = field(default_factory=list)
    targets: list[tuple[float, float, float]] = field(default_factory=list)
    rails: list[tuple[tuple[float, float], tuple[float, float]]] = field(default_factory=list)


def trace(reading: Reading) -> RunTrace:
    """Gather the plot's data from every milestone, robot state, joint state and target."""
    run = RunTrace()
    joints: JointState | None = None
    last_print: dict[str, tuple[float, float, float]] = {}
    topics = [MILESTONE_KEY, ROBOT_STATE_KEY, JOINT_STATE_KEY, TARGET_KEY]
    for record in reading.records(topics=topics):
        try:
            message = decode(record.topic, record.data)
        except MessageError:
            continue  # a foreign or damaged message: the rest still plots
        if isinstance(message, Milestone):
            run.planned[message.i] = message
            _add_target(run, message.target)
            target_xy = (message.target[0], message.target[1])
            if not run.rails or run.rails[-1][1] != target_xy:  # a new target starts a rail
                run.rails.append(((message.com[0], message.com[1]), target_xy))
        elif isinstance(message, JointState):
            joints = message
        elif isinstance(message, Target) and message.frame == "world":
            _add_target(run, (message.x, message.y, message.theta))
        elif isinstance(message, RobotState):
            x, y, _ = measured_com(message, joints)
            run.com.append((x, y))
            for side, sole, touching in (
                ("left", message.left_foot, message.contacts.left),
                ("right", message.right_foot, message.contacts.right),
            ):
                pose = (sole[0], sole[1], sole[3])
                previous = last_print.get(side)
                moved = previous is None or math.dist(previous[:2], pose[:2]) > TOUCHDOWN_MOVE_M
                if touching and moved:
                    run.footprints.append((side, pose))
                    last_print[side] = pose
    return run


def _add_target(run: RunTrace, target: tuple[float, float, float]) -> None:
    if not run.targets or math.dist(run.targets[-1][:2], target[:2]) > 1e-6:
        run.targets.append(tuple(target))  # type: ignore[arg-type]


COLOURS = {"left": "tab:blue", "right": "tab:red"}


def plot_run(run: RunTrace, output: str | Path, title: str) -> None:
    """Draw ``run`` as a top view PNG at ``output`` (matplotlib, Agg backend)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    figure, axes = plt.subplots(figsize=(8, 8))
    try:
        _draw_soles(axes, run)
        _draw_paths(axes, run)
        _draw_targets(axes, run)
        _finish(axes, title)
        figure.savefig(output, dpi=100)
    except OSError as error:
        raise LogToolError(f"cannot write {output}: {error.strerror or error}") from None
    finally:
        plt.close(figure)


def _draw_soles(axes: Axes, run: RunTrace) -> None:
    """The measured soles filled, the planned ones dashed (world frame, m)."""
    from matplotlib.patches import Polygon

    for side, (x, y, yaw) in run.footprints:
        axes.add_patch(
            Polygon(sole_corners(x, y, yaw), closed=True, alpha=0.35, color=COLOURS[side])
        )
    for milestone in _milestones(run):
        for side, (x, y, yaw) in (("left", milestone.left), ("right", milestone.right)):
            axes.add_patch(
                Polygon(
                    sole_corners(x, y, yaw),
                    closed=True,
                    fill=False,
                    linestyle="--",
                    edgecolor=COLOURS[side],
                )
            )


def _draw_paths(axes: Axes, run: RunTrace) -> None:
    """The planned COM, the virtual rails and the measured COM (world frame, m)."""
    milestones = _milestones(run)
    if milestones:
        axes.plot(
            [m.com[0] for m in milestones],
            [m.com[1] for m in milestones],
            "o-",
            color="tab:orange",
            markersize=3,
            label="planned COM",
        )
    for index, ((x0, y0), (x1, y1)) in enumerate(run.rails):
        label = "virtual rail" if index == 0 else None
        axes.plot([x0, x1], [y0, y1], ":", color="tab:purple", linewidth=2, label=label)
    if run.com:
        axes.plot(*zip(*run.com, strict=True), "-", color="goldenrod", label="measured COM")


def _draw_targets(axes: Axes, run: RunTrace) -> None:
    """Each target as a star with an arrow along its heading (world frame, m and rad)."""
    for index, (x, y, theta) in enumerate(run.targets):
        axes.plot(x, y, "*", color="m", markersize=14, label="target" if index == 0 else None)
        axes.annotate(
            "", (x + 0.1 * math.cos(theta), y + 0.1 * math.sin(theta)), (x, y),
            arrowprops={"arrowstyle": "->", "color": "m"},
        )  # fmt: skip


def _finish(axes: Axes, title: str) -> None:
    """Legend entries for the soles, equal axes in m, grid and ``title``."""
    axes.plot([], [], "s", color=COLOURS["left"], alpha=0.35, label="measured left sole")
    axes.plot([], [], "s", color=COLOURS["right"], alpha=0.35, label="measured right sole")
    axes.plot([], [], "--", color="gray", label="planned soles (dashed)")
    axes.set_aspect("equal")
    axes.autoscale_view()
    axes.margins(0.1)
    axes.grid(True, alpha=0.3)
    axes.set_xlabel("x (m)")
    axes.set_ylabel("y (m)")
    axes.set_title(title)
    axes.legend(loc="best", fontsize="small")


def _milestones(run: RunTrace) -> list[Milestone]:
    """The planned milestones of ``run`` in index order."""
    return [run.planned[i] for i in sorted(run.planned)]


def plot_recording(path: str | Path, output: str | Path) -> tuple[RunTrace, Reading]:
    """Draw the recording at ``path`` as a top-view PNG at ``output`` (world frame, m); returns
    the trace plotted and the reading (for its truncation note).
    `LogToolError` if there is nothing to plot."""
    reading = Reading(Path(path))
    run = trace(reading)
    if not run.planned and not run.com:
        raise LogToolError(f"{path}: no {MILESTONE_KEY} or {ROBOT_STATE_KEY} messages to plot")
    plot_run(run, output, Path(path).name)
    return run, reading
