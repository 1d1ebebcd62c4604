"""The navigator's parameters for railstep's own humanoid (robot_sim's model)."""

from __future__ import annotations

# robot_sim.model, not robot_sim.kinematics: the sole size and leg reach need no numpy, and
# the api (its /state and monitor) builds these at start-up, each restart after a kill -9
# included (~1 s of import at load 10).
from robot_sim.model import FOOT_LENGTH, FOOT_WIDTH, ROBOT_P_FC, robot_landing_area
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
