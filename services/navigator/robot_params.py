"""The navigator's parameters for railstep's own humanoid (robot_sim's kinematics)."""

from __future__ import annotations

from robot_sim.model import ROBOT_P_FC, robot_landing_area
from services.navigator.params import FootShape, LandingArea, NavigatorParams

ROBOT_THETA_FB = 0.0  # rad: the humanoid's canonical stance has both soles along the base


def robot_canonical_offsets() -> tuple[tuple[float, float], float]:
    """p_FC (m, base frame) and theta_FB (rad) of the humanoid's canonical stance: what the api
    compares an arrival with, without robot_sim.kinematics (numpy: ~1 s of its start-up at
    load 10)."""
    return tuple(ROBOT_P_FC), ROBOT_THETA_FB


def robot_navigator_params() -> NavigatorParams:
    """p_FC, the landing area derived from leg reach, and the sole size of the humanoid."""
    from robot_sim.kinematics import FOOT_LENGTH, FOOT_WIDTH  # numpy: only who plans needs it

    area = robot_landing_area()
    p_fc, theta_fb = robot_canonical_offsets()
    return NavigatorParams(
        p_fc=p_fc,
        theta_fb=theta_fb,
        landing_area=LandingArea(tuple(area["x"]), tuple(area["y"]), tuple(area["theta"])),
        foot=FootShape(FOOT_LENGTH, FOOT_WIDTH),
    )
