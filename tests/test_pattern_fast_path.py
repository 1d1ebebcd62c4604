"""The pattern generator's fast tick (issue 16) against the straightforward formulation.

The tick core runs on plain floats: the preview servo's state (`preview.PreviewAxes`), the
whole-body IK (`kinematics.solve_whole_body_floats` on `leg_chain.leg_ik_moment`) and the
joint commander. Here the same walk is planned twice, tick for tick on the same measurements:
by the fast code, and by the NumPy formulation it replaced, kept below as the reference
(cart-table state as a (3, 2) array, the preview sum as the dot of the gains with the
reference window, the whole-body COM summed over `leg_chain.chain`'s link frames, the leg
angles from `leg_chain.ik`). They must agree to rounding.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planar import Pose2
from robot_sim import kinematics as k
from robot_sim import leg_chain as lc
from robot_sim import model
from robot_sim.kinematic_backend import KinematicBackend
from services.pattern_generator.acceptance import MIN_STEP, StepAcceptance
from services.pattern_generator.commander import (
    PELVIS_GAIN,
    JointCommander,
    default_config,
    task_space_target,
)
from services.pattern_generator.generator import PatternGenerator
from services.pattern_generator.preview import PreviewGains
from services.simulation import plans
from services.simulation.walk import measured_stance
from tests.test_ik import chain_moment


class ReferencePreview:
    """Kajita 2003 eq. (11) and (14) on NumPy arrays, as the pattern generator had it."""

    def __init__(self, gains: PreviewGains, com_xy: tuple[float, float]) -> None:
        self.gains = gains
        self.state = np.zeros((3, 2))  # rows c, dc, ddc; columns x, y
        self.state[0] = com_xy
        self.err_sum = np.zeros(2)

    def com_xy(self) -> tuple[float, float, float, float]:
        return (*(float(v) for v in self.state[0]), *(float(v) for v in self.state[1]))

    def zmp_xy(self) -> tuple[float, float]:
        zmp = self.gains.c @ self.state  # eq. (8)
        return float(zmp[0]), float(zmp[1])

    def step_previewed(self, ref_x, ref_y, preview_x, preview_y):  # type: ignore[no-untyped-def]
        g = self.gains
        self.err_sum += g.c @ self.state - np.array([ref_x, ref_y])
        u = -g.gi * self.err_sum - g.gx @ self.state - np.array([preview_x, preview_y])
        self.state = g.a @ self.state + g.b[:, None] * u
        return u

    def transform(self, rot, before, after) -> None:  # type: ignore[no-untyped-def]
        cr, sr = math.cos(rot), math.sin(rot)
        m = np.array([[cr, -sr], [sr, cr]])
        rel = self.state[0] - np.asarray(before)
        self.state[0] = np.asarray(after) + m @ rel
        self.state[1] = m @ self.state[1]
        self.state[2] = m @ self.state[2]
        self.err_sum = m @ self.err_sum


def reference_com(pelvis, rot, q) -> tuple[float, float, float]:  # type: ignore[no-untyped-def]
    """Whole-body COM (m): upper body plus each leg summed over its chain's link frames."""
    ux, uy, uz = lc.apply(rot, k._UPPER_COM_IN_PELVIS)
    lx, ly, lz = chain_moment(pelvis, rot, q[:6], "left")
    rx, ry, rz = chain_moment(pelvis, rot, q[6:], "right")
    mu = k._UPPER_MASS
    return (
        (mu * (pelvis[0] + ux) + lx + rx) / k.TOTAL_MASS,
        (mu * (pelvis[1] + uy) + ly + ry) / k.TOTAL_MASS,
        (mu * (pelvis[2] + uz) + lz + rz) / k.TOTAL_MASS,
    )


def reference_solve(target: k.TaskSpaceTarget, guess, tol: float):  # type: ignore[no-untyped-def]
    """The whole-body IK's Newton-Broyden iteration on `ik` and `reference_com`."""
    c = np.asarray(target.com, dtype=float)
    rot, jac, _ = k._yaw_frame(float(target.pelvis_yaw), math.copysign(1.0, target.pelvis_yaw))
    jac = np.array(jac).reshape(3, 3)
    soles = {s: getattr(target, f"{s}_sole") for s in model.SIDES}
    offset = np.array(k._nominal_linearisation()[0])
    p = c + np.array(rot).reshape(3, 3) @ offset if guess is None else np.asarray(guess)
    err_prev = step = None
    for _ in range(20):
        q = sum(
            (lc.ik(tuple(p), rot, tuple(soles[s][:3]), lc.rz(soles[s][3]), s) for s in model.SIDES),
            (),
        )
        com = np.array(reference_com(tuple(p), rot, q))
        err = c - com
        if np.max(np.abs(err)) < tol:
            return np.array(q), p, com
        if step is not None:
            jac = jac + np.outer((err_prev - err) - jac @ step, step) / (step @ step)
        step = np.linalg.solve(jac, err)
        err_prev, p = err, p + step
    raise ValueError("reference whole-body IK did not converge")


class ReferenceCommander:
    """JointCommander's warm start and pelvis feedback on NumPy arrays and `reference_solve`."""

    def __init__(self, tol: float = 1e-4, ratio: float = 0.8, gain: float = PELVIS_GAIN) -> None:
        self.tol, self.ratio, self.gain = tol, ratio, gain
        self.pelvis = self.com = None
        self.corr = np.zeros(2)

    def __call__(self, sample, base) -> np.ndarray:  # type: ignore[no-untyped-def]
        target = task_space_target(sample)
        com = np.array(target.com)
        if self.pelvis is not None:
            planned = self.pelvis[:2] - self.corr / self.ratio
            self.corr = self.gain * (planned - np.array(base[:2]))
            com[:2] += self.corr
        guess = None if self.pelvis is None else self.pelvis + (com - self.com) / self.ratio
        target = k.TaskSpaceTarget(tuple(com), target.pelvis_yaw, target.left_sole,
                                   target.right_sole)  # fmt: skip
        q, self.pelvis, self.com = reference_solve(target, guess, self.tol)
        return q


def test_a_turning_walk_commands_the_same_joints_as_the_reference_formulation() -> None:
    """Straight, turning and sideways steps on the exact kinematic robot: every tick's sample
    and joint targets equal the reference's to rounding, and the steps land on target."""
    start = plans.canonical(Pose2(0.0, 0.0, 0.0))
    incs = [(0.025, 0.0, 0.0), (0.05, 0.0, 0.15), (0.05, 0.01, 0.25), (0.04, -0.01, 0.25),
            (0.0, 0.03, -0.2), (0.03, 0.0, -0.25), (-0.03, 0.0, 0.0)]  # fmt: skip
    steps = iter(plans.body_path(start, incs))
    backend = KinematicBackend()
    obs = backend.reset(Pose2(*start.left), Pose2(*start.right))
    fast = PatternGenerator(measured_stance(obs), default_config())
    ref = PatternGenerator(measured_stance(obs), default_config())
    ref.preview = ReferencePreview(ref.gains, ref.preview.com_xy()[:2])  # type: ignore[assignment]
    fast_cmd, ref_cmd = JointCommander(pelvis_gain=PELVIS_GAIN), ReferenceCommander()
    accept_fast, accept_ref = StepAcceptance(MIN_STEP), StepAcceptance(MIN_STEP)
    worst_q = worst_com = 0.0
    for _ in range((len(incs) + 4) * fast.config.n_step):
        measured = measured_stance(obs)
        a, b = fast.tick(measured), ref.tick(measured)
        # The reference now and the preview sum the tick used, against the plain window.
        window = fast._ref.window(a.tick, fast.gains.horizon + 1)
        terms = fast._ref.preview_terms(a.tick, fast.gains.gd)
        assert terms[:2] == window[0].tolist()
        worst_com = max(worst_com, *np.abs(terms[2:] - fast.gains.gd @ window[1:]))
        assert (a.phase, a.step_index, a.touchdown) == (b.phase, b.step_index, b.touchdown)
        worst_com = max(
            worst_com, *(abs(x - y) for x, y in zip(a.com + a.zmp, b.com + b.zmp, strict=True))
        )
        if a.wants_milestone:
            footstep = next(steps, None)
            accept_fast.offer(fast, footstep)
            accept_ref.offer(ref, footstep)
        q = fast_cmd(a, obs.base)
        worst_q = max(worst_q, float(np.max(np.abs(q - ref_cmd(b, obs.base)))))
        obs = backend.step(q)
    assert fast.steps_started == len(incs) + 1 and fast.standing
    assert fast_cmd.failures == 0
    assert worst_com < 1e-12 and worst_q < 1e-9, (worst_com, worst_q)
    final = plans.body_path(start, incs)[-1]
    got = measured_stance(obs)
    for side in model.SIDES:
        want, have = final.foot(side), got.foot(side)
        assert math.hypot(have.x - want.x, have.y - want.y) < 0.005
        assert abs(math.remainder(have.theta - want.theta, 2 * math.pi)) < math.radians(2.0)


@settings(max_examples=300, deadline=None)
@given(
    side=st.sampled_from(model.SIDES),
    pelvis=st.tuples(st.floats(-0.05, 0.05), st.floats(-0.05, 0.05), st.floats(0.16, 0.24)),
    pelvis_rpy=st.tuples(st.floats(-0.2, 0.2), st.floats(-0.2, 0.2), st.floats(-3.2, 3.2)),
    sole=st.tuples(st.floats(-0.08, 0.08), st.floats(-0.1, 0.1), st.floats(-0.01, 0.04)),
    sole_rpy=st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(-3.2, 3.2)),
)
def test_leg_ik_moment_is_the_ik_and_the_chain_moment(side, pelvis, pelvis_rpy, sole, sole_rpy):  # type: ignore[no-untyped-def]
    """Angles equal to the bit, moment to rounding, the same error when unreachable; and the
    angles put the sole on target (forward kinematics round trip < 1e-9 m)."""

    def rot(rpy) -> lc.Mat:  # type: ignore[no-untyped-def]
        r = lc.rot_axis(lc.rot_axis(lc.rz(rpy[2]), "y", rpy[1]), "x", rpy[0])
        return r

    r_pelvis, r_sole = rot(pelvis_rpy), rot(sole_rpy)
    target = lc.sole_target(sole, r_sole, side)
    try:
        q = lc.ik(pelvis, r_pelvis, sole, r_sole, side)
    except lc.Unreachable as expected:
        with pytest.raises(lc.Unreachable) as got:
            lc.leg_ik_moment(pelvis, r_pelvis, target)
        assert str(got.value) == str(expected)
        assert (got.value.hip, got.value.distance) == (expected.hip, expected.distance)
        return
    q_fast, *moment = lc.leg_ik_moment(pelvis, r_pelvis, target)
    assert q_fast == q
    ref = chain_moment(pelvis, r_pelvis, q, side)
    assert max(abs(a - b) for a, b in zip(moment, ref, strict=True)) < 1e-14
    p, r = lc.chain(pelvis, r_pelvis, q_fast, side)[6]
    assert max(abs(a - b) for a, b in zip(p, sole, strict=True)) < 1e-9
    assert max(abs(a - b) for a, b in zip(r, r_sole, strict=True)) < 1e-9
