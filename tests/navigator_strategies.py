"""Hypothesis strategies shared by the navigator property tests and the walking tests."""

from __future__ import annotations

import math

from hypothesis import assume
from hypothesis import strategies as st

from planar import Pose2, Stance, compose, wrap_angle
from services.navigator.overlap import FootOverlap
from services.navigator.params import FootShape, LandingArea, NavigatorParams


def _yaw() -> st.SearchStrategy[float]:
    near_pi = st.floats(math.pi - 1e-6, math.pi).flatmap(lambda a: st.sampled_from([a, -a]))
    return st.one_of(st.floats(-math.pi, math.pi), near_pi, st.sampled_from([math.pi, 0.0]))


@st.composite
def landing_setups(draw) -> NavigatorParams:
    """Random p_FC, theta_FB, foot and a landing area holding the canonical stance inside, the
    soles apart there: the navigator's precondition (`check_canonical_stance`)."""
    half_width = draw(st.floats(0.04, 0.12))
    theta_fb = draw(st.floats(-0.2, 0.2))
    foot = FootShape(draw(st.floats(0.05, 0.15)), draw(st.floats(0.03, 0.08)))
    cx, cy = -2 * half_width * math.sin(theta_fb), 2 * half_width * math.cos(theta_fb)
    ctheta = 2 * theta_fb
    ext = [draw(st.floats(0.01, 0.10)) for _ in range(4)]
    turn = [draw(st.floats(0.05, 1.2)) for _ in range(2)]
    area = LandingArea(
        (cx - ext[0], cx + ext[1]),
        (cy - ext[2], cy + ext[3]),
        (max(-math.pi, ctheta - turn[0]), min(math.pi, ctheta + turn[1])),
    )
    assume(FootOverlap(foot).gap(Pose2(cx, cy, ctheta)) > 1e-3)  # soles a millimetre apart
    return NavigatorParams(p_fc=(0.0, half_width), theta_fb=theta_fb, landing_area=area, foot=foot)


@st.composite
def stances_in(draw, params: NavigatorParams) -> Stance:
    """A stance whose left foot lies in the area seen from the right foot, soles apart."""
    area = params.landing_area
    right = Pose2(draw(st.floats(-1, 1)), draw(st.floats(-1, 1)), draw(_yaw()))
    rel = Pose2(draw(st.floats(*area.x)), draw(st.floats(*area.y)), draw(st.floats(*area.theta)))
    assume(not FootOverlap(params.foot).overlaps_relative(rel))
    return Stance(compose(right, rel), right)


@st.composite
def target_sequences(draw, near: Pose2) -> list[Pose2]:
    """1-4 targets within 1.5 m of `near`, behind it too, yaws near +-pi included."""
    count = draw(st.integers(1, 4))
    targets = []
    for _ in range(count):
        distance, bearing = draw(st.floats(0.0, 1.5)), draw(st.floats(-math.pi, math.pi))
        targets.append(
            Pose2(
                near.x + distance * math.cos(near.theta + bearing),
                near.y + distance * math.sin(near.theta + bearing),
                wrap_angle(draw(_yaw())),
            )
        )
    return targets
