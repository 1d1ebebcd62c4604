"""Swing-foot trajectories: rest at both ends, exact landing, clearance, short-way yaw."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planar import Pose2, wrap_angle
from services.pattern_generator.swing import SwingTrajectory, quintic

coord = st.floats(-1.0, 1.0)
yaw = st.floats(-math.pi, math.pi)


@settings(deadline=None)  # a loaded machine is no failure: speed goes to bench/
@given(coord, coord, yaw, coord, coord, yaw, st.floats(0.0, 0.05))
def test_swing_starts_and_ends_at_rest_on_its_poses(x0, y0, a0, x1, y1, a1, h) -> None:
    tr = SwingTrajectory(Pose2(x0, y0, a0), Pose2(x1, y1, a1), 0.4, h)
    assert tr.sample(0.0) == pytest.approx((x0, y0, 0.0, wrap_angle(a0)), abs=1e-12)
    assert tr.sample(0.4) == (x1, y1, 0.0, wrap_angle(a1))
    assert tr.velocity(0.0) == pytest.approx((0.0, 0.0, 0.0, 0.0), abs=1e-12)
    assert tr.velocity(0.4) == pytest.approx((0.0, 0.0, 0.0, 0.0), abs=1e-9)


def test_velocity_is_the_derivative_of_the_position() -> None:
    tr = SwingTrajectory(Pose2(0.0, 0.1, 0.2), Pose2(0.08, 0.12, 0.5), 0.4, 0.03)
    h = 1e-6
    for t in (0.05, 0.13, 0.2, 0.31):
        num = [(b - a) / (2 * h) for a, b in zip(tr.sample(t - h), tr.sample(t + h), strict=True)]
        assert tr.velocity(t) == pytest.approx(num, rel=1e-5, abs=1e-7)


def test_clearance_peaks_mid_swing_and_stays_above_ground() -> None:
    tr = SwingTrajectory(Pose2(0.0, 0.0, 0.0), Pose2(0.1, 0.0, 0.0), 0.4, 0.03)
    zs = [tr.sample(0.4 * i / 100)[2] for i in range(101)]
    assert max(zs) == pytest.approx(0.03)
    assert zs[50] == pytest.approx(0.03)
    assert all(z > 0.0 for z in zs[1:-1])


def test_yaw_goes_the_short_way_across_pi() -> None:
    tr = SwingTrajectory(Pose2(0.0, 0.0, 3.0), Pose2(0.0, 0.0, -3.0), 0.4, 0.03)
    mid = tr.sample(0.2)[3]
    assert abs(abs(mid) - math.pi) < 1e-9  # through pi, not through 0
    assert all(-math.pi < tr.sample(0.4 * i / 20)[3] <= math.pi for i in range(21))


def test_quintic_is_monotone_with_flat_ends() -> None:
    vals = [quintic(i / 50)[0] for i in range(51)]
    assert vals[0] == 0.0 and vals[-1] == 1.0
    assert all(b >= a for a, b in zip(vals, vals[1:], strict=False))
    assert quintic(0.0)[1] == 0.0 and quintic(1.0)[1] == 0.0
