"""The pieces under the method: angles, the exact largest s, the overlap test."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planar import Pose2, midpoint, relative_pose, wrap_angle
from services.navigator.feasible import largest_feasible_s, linear_wrapped_band, sinusoid_band
from services.navigator.overlap import FootOverlap
from services.navigator.params import FootShape
from services.navigator.rail import VirtualRail
from services.navigator.stance_check import mirrored_in_support
from tests.navigator_strategies import landing_setups, stances_in, target_sequences

finite = st.floats(-1.0, 1.0)


@given(st.floats(-100.0, 100.0))
def test_angles_wrap_into_minus_pi_excluded_to_pi_included(angle):
    wrapped = wrap_angle(angle)
    assert -math.pi < wrapped <= math.pi
    assert math.isclose(math.cos(wrapped), math.cos(angle), abs_tol=1e-9)
    assert math.isclose(math.sin(wrapped), math.sin(angle), abs_tol=1e-9)


def test_wrap_of_minus_pi_is_pi_and_the_mean_yaw_is_circular():
    assert wrap_angle(-math.pi) == math.pi
    a, b = Pose2(0, 0, math.pi - 0.1), Pose2(0, 0, -math.pi + 0.1)
    assert abs(midpoint(a, b).theta) == pytest.approx(math.pi)


@settings(max_examples=400, deadline=None)  # a loaded CI machine is slow, not wrong
@given(
    finite,
    finite,
    finite,
    st.floats(-4, 4),
    st.floats(-math.pi, math.pi),
    finite,
    st.floats(0.0, 1.0),
)
def test_the_sinusoid_band_is_exact_against_a_dense_scan(a, b, m, phase, w, lo, width):
    hi = lo + width
    intervals = sinusoid_band(a, b, m, phase, w, lo, hi)
    for k in range(401):
        s = k / 400
        g = a + b * s + m * math.cos(phase + w * s)
        inside = any(lo_ - 1e-12 <= s <= h + 1e-12 for lo_, h in intervals)
        if lo + 1e-9 < g < hi - 1e-9:
            assert inside, (s, g, intervals)
        elif g < lo - 1e-9 or g > hi + 1e-9:
            assert not inside, (s, g, intervals)
    for lo_, h in intervals:  # the ends are the faces to 1e-9
        for s in (lo_, h):
            g = a + b * s + m * math.cos(phase + w * s)
            assert lo - 1e-9 <= g <= hi + 1e-9


@settings(deadline=None)
@given(st.floats(-7, 7), st.floats(-math.pi, math.pi), st.floats(-math.pi, 0), st.floats(0, 3))
def test_the_wrapped_yaw_band_is_exact(c, w, lo, width):
    """Angles compare modulo 2 pi: a yaw of pi lies in a range that starts at -pi."""
    hi = min(math.pi, lo + width)
    intervals = linear_wrapped_band(c, w, lo, hi)
    for k in range(201):
        s = k / 200
        yaws = [wrap_angle(c + w * s) + turns * math.tau for turns in (-1, 0, 1)]
        inside = any(lo_ - 1e-12 <= s <= h + 1e-12 for lo_, h in intervals)
        if any(lo + 1e-9 < yaw < hi - 1e-9 for yaw in yaws):
            assert inside
        elif all(yaw < lo - 1e-9 or yaw > hi + 1e-9 for yaw in yaws):
            assert not inside


@st.composite
def rails(draw):
    params = draw(landing_setups())
    stance = draw(stances_in(params))
    target = draw(target_sequences(midpoint(stance.left, stance.right)))[0]
    return params, stance, target, draw(st.sampled_from(["left", "right"]))


@settings(max_examples=300, deadline=None)
@given(rails())
def test_the_largest_s_is_feasible_and_no_sampled_larger_s_is(case):
    params, stance, target, side = case
    overlap = FootOverlap(params.foot)
    support = stance.foot("right" if side == "left" else "left")
    rail = VirtualRail(midpoint(stance.left, stance.right), target)
    s_max = largest_feasible_s(rail, side, support, params, overlap)

    def feasible(s):
        foot = rail.foot(side, s, params.p_fc, params.theta_fb)
        seen = mirrored_in_support(stance.with_foot(side, foot), side)
        return params.landing_area.contains(seen, 0.0) and not overlap.overlaps(foot, support)

    samples = [k / 500 for k in range(501)]
    if s_max is not None:
        foot = rail.foot(side, s_max, params.p_fc, params.theta_fb)
        seen = mirrored_in_support(stance.with_foot(side, foot), side)
        assert params.landing_area.contains(seen, 1e-9) and not overlap.overlaps(foot, support)
    # Above s_max, only clear islands narrower than the overlap search's step (1/64) may hide.
    above = [s for s in samples if (s_max is None or s > s_max + 1e-6) and feasible(s)]
    for run in runs_of_consecutive(above, 1 / 500):
        assert run[-1] - run[0] < 1 / 64, (s_max, run)


def runs_of_consecutive(values: list[float], spacing: float) -> list[list[float]]:
    runs: list[list[float]] = []
    for value in values:
        if runs and value - runs[-1][-1] <= spacing * 1.5:
            runs[-1].append(value)
        else:
            runs.append([value])
    return runs


@settings(max_examples=500, deadline=None)
@given(st.floats(-0.15, 0.15), st.floats(-0.15, 0.15), st.floats(-math.pi, math.pi))
def test_the_overlap_test_agrees_with_sampled_sole_points(x, y, theta):
    foot = FootShape(0.10, 0.065)
    overlap = FootOverlap(foot).overlaps_relative(Pose2(x, y, theta))
    inside_support = 0
    for i in range(21):
        for j in range(13):
            px, py = (i / 20 - 0.5) * foot.length, (j / 12 - 0.5) * foot.width
            c, s = math.cos(theta), math.sin(theta)
            qx, qy = x + c * px - s * py, y + s * px + c * py
            if abs(qx) < 0.5 * foot.length - 1e-3 and abs(qy) < 0.5 * foot.width - 1e-3:
                inside_support += 1
    if inside_support:
        assert overlap
    far = relative_pose(Pose2(x, y, theta), Pose2(0, 0, 0))
    if math.hypot(far.x, far.y) > math.hypot(foot.length, foot.width):
        assert not overlap
