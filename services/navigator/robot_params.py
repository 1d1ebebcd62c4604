"""The navigator's parameters for railstep's own humanoid (robot_sim's kinematics)."""

from __future__ import annotations

from robot_sim.kinematics import FOOT_LENGTH, FOOT_WIDTH
from robot_sim.model import ROBOT_P_FC, robot_landing_area
from services.navigator.params import FootShape, LandingArea, NavigatorParams


def robot_navigator_params() -> NavigatorParams:
    """p_FC, the landing area derived from leg reach, and the sole size of the humanoid."""
    area = robot_landing_area()
    return NavigatorParams(
        p_fc=tuple(ROBOT_P_FC),
        theta_fb=0.0,
        landing_area=LandingArea(tuple(area["x"]), tuple(area["y"]), tuple(area["theta"])),
        foot=FootShape(FOOT_LENGTH, FOOT_WIDTH),
    )
