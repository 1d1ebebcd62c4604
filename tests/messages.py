"""Messages the tests build: a robot standing still and a milestone, any field overridable."""

from __future__ import annotations

from typing import Any

from schemas import Contacts, Milestone, RobotState


def standing_state(
    x: float = 0.0,
    y: float = 0.0,
    yaw: float = 0.0,
    *,
    t: float = 1.0,
    height: float = 0.8,
    half_width: float = 0.1,
    **fields: Any,
) -> RobotState:
    """A robot standing at (x, y) m facing ``yaw`` rad (world frame): its base ``height`` m up,
    both soles down ``half_width`` m either side of (x, y) along world y, at the base's yaw;
    no centre of pressure, step 0, not walking. ``fields`` override any RobotState field."""
    values: dict[str, Any] = {
        "t": t,
        "base": (x, y, height, 0.0, 0.0, yaw),
        "left_foot": (x, y + half_width, 0.0, yaw),
        "right_foot": (x, y - half_width, 0.0, yaw),
        "contacts": Contacts(left=True, right=True),
        "cop": None,
        "fallen": False,
        "step": 0,
    }
    return RobotState(**(values | fields))


def milestone(
    i: int = 0,
    *,
    t: float = 0.0,
    swing: str | None = "left",
    left: tuple[float, float, float] = (0.0, 0.1, 0.0),
    right: tuple[float, float, float] = (0.0, -0.1, 0.0),
    **fields: Any,
) -> Milestone:
    """Milestone ``i`` (soles and COM as (x, y, theta) in m, m, rad, world frame): by default
    the COM at the origin aiming at it, feasible, no escape. ``fields`` override any field."""
    values: dict[str, Any] = {
        "com": (0.0, 0.0, 0.0),
        "target": (0.0, 0.0, 0.0),
        "feasible": True,
        "escape": False,
    }
    return Milestone(t=t, i=i, swing=swing, left=left, right=right, **(values | fields))
