"""What the monitor draws, as pure functions of the latest messages (world frame, m and rad).

The page only maps world coordinates to the screen: every polygon and path is computed here,
so the geometry is tested without a browser. Frames are plain JSON-ready dicts; coordinates
are rounded to 0.1 mm to keep the 30 Hz stream small.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from planar import Pose2, canonical_stance, compose
from schemas import (
    LogRecord,
    Milestone,
    NavigatorPlan,
    PlannedLandingArea,
    PlannedRail,
    RobotState,
)
from schemas.messages import Message
from services.navigator.params import FootShape, NavigatorParams
from services.navigator.rail import VirtualRail

Point = list[float]
Polygon = list[Point]

DIGITS = 4  # 0.1 mm, 1e-4 rad: finer than anything the page can show
MAX_MILESTONES = 64  # steps kept: the desired COM path of the last ~30 s of walking
MAX_PATH_POINTS = 600  # measured base path points kept
PATH_SPACING_M = 0.01  # a base point is kept once the base moved this far from the last
PATH_JUMP_M = 1.0  # a jump this large is a new run (reset, replay loop): the path restarts
MAX_LOGS = 20  # log lines shown in the side panel
RAIL_SAMPLES = (0.0, 0.25, 0.5, 0.75, 1.0)  # s of the canonical feet drawn along the rail
MAX_PLANNED = 4  # planned footsteps drawn ahead of the robot


def _r(value: float) -> float:
    return round(value, DIGITS)


def pose_list(pose: Sequence[float]) -> Point:
    """A pose or point as a JSON list, rounded for the page (m, rad)."""
    return [_r(v) for v in pose]


def rectangle(pose: Pose2, length: float, width: float) -> Polygon:
    """Corners (counter-clockwise) of a length x width rectangle centred on ``pose``."""
    half_l, half_w = 0.5 * length, 0.5 * width
    local = ((half_l, half_w), (-half_l, half_w), (-half_l, -half_w), (half_l, -half_w))
    return [pose_list(compose(pose, Pose2(x, y, 0.0))[:2]) for x, y in local]


def sole_polygon(pose: Pose2, foot: FootShape) -> Polygon:
    """Corners (world, m) of the sole outline at ``pose``."""
    return rectangle(pose, foot.length, foot.width)


def landing_box(area: PlannedLandingArea) -> tuple[Polygon, Point]:
    """The swing foot's landing box as the navigator published it (a box in the support
    sole's frame, mirrored for a right swing foot): its world corners and world yaw range."""
    support = _pose2(area.support)
    (x0, x1), (y0, y1) = area.x, area.y
    corners = ((x1, y1), (x0, y1), (x0, y0), (x1, y0))
    polygon = [pose_list(compose(support, Pose2(x, y, 0.0))[:2]) for x, y in corners]
    return polygon, [_r(support.theta + area.theta[0]), _r(support.theta + area.theta[1])]


def stance_polygons(
    com: Pose2, p_fc: tuple[float, float], theta_fb: float, foot: FootShape
) -> dict[str, Any]:
    """The canonical stance of a COM configuration: both soles, eq. (9)-(10)."""
    stance = canonical_stance(com, p_fc, theta_fb)
    return {
        "left": sole_polygon(stance.left, foot),
        "right": sole_polygon(stance.right, foot),
        "left_pose": pose_list(stance.left),
        "right_pose": pose_list(stance.right),
    }


def _pose2(values: Sequence[float]) -> Pose2:
    return Pose2(float(values[0]), float(values[1]), float(values[2]))


def sole_pose(sole: Sequence[float]) -> Pose2:
    """A measured sole [x, y, z, yaw] on the ground: (x, y, yaw)."""
    return Pose2(float(sole[0]), float(sole[1]), float(sole[3]))


def rail_drawing(published: PlannedRail, foot: FootShape) -> dict[str, Any]:
    """The virtual rail the navigator published: the straight COM path and the canonical feet
    along it, (14)-(19), with the navigator's own p_FC and theta_FB."""
    rail = VirtualRail(_pose2(published.start), _pose2(published.goal))
    landing_s = published.s
    samples = []
    for s in RAIL_SAMPLES:
        for side in ("left", "right"):
            pose = rail.foot(side, s, published.p_fc, published.theta_fb)
            samples.append({"s": s, "side": side, "polygon": sole_polygon(pose, foot)})
    return {
        "i": published.i,
        "start": pose_list(published.start),
        "goal": pose_list(published.goal),
        "feet": samples,
        "s": None if landing_s is None else _r(landing_s),
        "landing_com": None if landing_s is None else pose_list(rail.com(landing_s)),
    }


@dataclass(frozen=True)
class History:
    """What the monitor remembers beyond the latest message (an immutable copy)."""

    milestones: tuple[Milestone, ...] = ()  # by increasing step index
    base_path: tuple[tuple[float, float], ...] = ()
    logs: tuple[LogRecord, ...] = ()
    robot_state: RobotState | None = None
    plan: NavigatorPlan | None = None  # the navigator's latest


class MonitorHistory:
    """Milestones, the navigator's plan, base path and log lines, fed by bus callbacks.

    Callbacks come from the bus's threads and frames are built in another: one lock.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._milestones: dict[int, Milestone] = {}
        self._path: deque[tuple[float, float]] = deque(maxlen=MAX_PATH_POINTS)
        self._logs: deque[LogRecord] = deque(maxlen=MAX_LOGS)
        self._robot_state: RobotState | None = None
        self._plan: NavigatorPlan | None = None

    def on_message(self, _key: str, message: Message) -> None:
        """Bus callback: keep the newest robot state, the milestones, the plan, the base path,
        logs."""
        with self._lock:
            if isinstance(message, RobotState):
                self._robot_state = message
                add_path_point(self._path, message.base[0], message.base[1])
            elif isinstance(message, Milestone):
                add_milestone(self._milestones, message)
            elif isinstance(message, LogRecord):
                self._logs.append(message)
            elif isinstance(message, NavigatorPlan):
                self._plan = message

    def snapshot(self) -> History:
        """An immutable copy of what the monitor draws from (taken under the lock)."""
        with self._lock:
            return History(
                milestones=tuple(self._milestones[i] for i in sorted(self._milestones)),
                base_path=tuple(self._path),
                logs=tuple(self._logs),
                robot_state=self._robot_state,
                plan=self._plan,
            )


def add_path_point(path: deque[tuple[float, float]], x: float, y: float) -> None:
    """Append the base position when it moved PATH_SPACING_M; restart after a jump."""
    if path:
        last_x, last_y = path[-1]
        distance = math.hypot(x - last_x, y - last_y)
        if distance > PATH_JUMP_M:
            path.clear()
        elif distance < PATH_SPACING_M:
            return
    path.append((x, y))


def add_milestone(milestones: dict[int, Milestone], milestone: Milestone) -> None:
    """Keep ``milestone`` as step i's plan; the plans after i were made from the one it
    replaces (or belong to an earlier run, after a replay loop), so they go."""
    _forget_from(milestones, milestone.i)
    milestones[milestone.i] = milestone
    _keep_last(milestones)


def _forget_from(table: dict[int, Any], i: int) -> None:
    for index in [index for index in table if index >= i]:
        del table[index]


def _keep_last(table: dict[int, Any]) -> None:
    while len(table) > MAX_MILESTONES:
        del table[min(table)]


def current_step(history: History, state: Mapping[str, Any]) -> int | None:
    """Index of the step the robot walks (or, standing, the next one it will walk).

    Without a robot (a replay of the navigator alone), the latest milestone's step.
    """
    step = state.get("step")
    if step is None:
        return history.milestones[-1].i if history.milestones else None
    if state.get("mode") == "walking":
        return int(step)
    return int(step) + 1


def build_scene(
    history: History, state: Mapping[str, Any], params: NavigatorParams, foot: FootShape
) -> dict[str, Any]:
    """Everything the page draws, from the /state report and the monitor's history.

    Measured feet, base and target come from ``state`` (the dict of GET /state), so a frame
    never disagrees with /state; milestones, the plan, paths and logs from ``history``.
    """
    scene: dict[str, Any] = {"feet": None, "base": None, "target": None, "target_stance": None}
    if state.get("left_foot") is not None and state.get("right_foot") is not None:
        left, right = sole_pose(state["left_foot"]), sole_pose(state["right_foot"])
        scene["feet"] = {
            "left": sole_polygon(left, foot),
            "right": sole_polygon(right, foot),
            "left_pose": pose_list(left),
            "right_pose": pose_list(right),
        }
    if state.get("base") is not None:
        base = state["base"]
        scene["base"] = pose_list((base[0], base[1], base[5]))
    scene["base_path"] = [pose_list(point) for point in history.base_path]
    scene["com_path"] = [pose_list(m.com[:2]) for m in history.milestones]

    # The target is /state's: Targets of every source, replayed ones too. A stop clears it,
    # though the last milestones, which still aim at it, stay on the map.
    target = state.get("target")
    milestones = history.milestones
    if target is not None:
        goal = Pose2(target["x"], target["y"], target["theta"])
        scene["target"] = pose_list(goal)
        # with the offsets the navigator published, else the configured ones
        p_fc, theta_fb = params.p_fc, params.theta_fb
        if history.plan is not None and history.plan.rail is not None:
            p_fc, theta_fb = history.plan.rail.p_fc, history.plan.rail.theta_fb
        scene["target_stance"] = stance_polygons(goal, p_fc, theta_fb, foot)

    step = current_step(history, state)
    ahead = [m for m in milestones if step is not None and m.i >= step and m.swing is not None]
    scene["step"] = step
    scene["planned"] = [
        {
            "i": m.i,
            "swing": m.swing,
            "pose": pose_list(m.left if m.swing == "left" else m.right),
            "polygon": sole_polygon(_pose2(m.left if m.swing == "left" else m.right), foot),
            "feasible": m.feasible,
            "escape": m.escape,
        }
        for m in ahead[:MAX_PLANNED]
    ]
    # The rail and the landing box are the navigator's own, as it published them.
    plan = history.plan
    scene["rail"] = None if plan is None or plan.rail is None else rail_drawing(plan.rail, foot)
    scene["landing_area"] = None
    if plan is not None and plan.landing_area is not None:
        polygon, yaw_range = landing_box(plan.landing_area)
        scene["landing_area"] = {
            "i": plan.landing_area.i,
            "swing": plan.landing_area.swing,
            "support": pose_list(plan.landing_area.support),
            "polygon": polygon,
            "yaw_range": yaw_range,
        }
    return scene


def log_lines(history: History) -> list[dict[str, Any]]:
    """The latest log records, oldest first."""
    return [
        {"t": record.t, "level": record.level, "service": record.service, "msg": record.message}
        for record in history.logs
    ]
