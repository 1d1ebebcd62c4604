"""Preview control of the cart-table model (Kajita 2003): Riccati solution, gains, tracking."""

from __future__ import annotations

import numpy as np
import pytest

from services.pattern_generator.preview import (
    GRAVITY,
    PreviewAxes,
    cart_table_matrices,
    preview_gains,
    solve_dare,
)

DT, ZC, PREVIEW = 0.005, 0.26, 1.6


def _augmented(dt: float, zc: float) -> tuple[np.ndarray, np.ndarray]:
    a, b, c = cart_table_matrices(dt, zc)
    at = np.zeros((4, 4))
    at[0, 0] = 1.0
    at[0, 1:] = (c @ a)[0]
    at[1:, 1:] = a
    bt = np.vstack([c @ b, b])
    return at, bt


def test_dare_solution_satisfies_the_riccati_equation() -> None:
    at, bt = _augmented(DT, ZC)
    q = np.diag([1.0, 0.0, 0.0, 0.0])
    r = np.array([[1e-6]])
    p = solve_dare(at, bt, q, r)
    rhs = at.T @ p @ at - at.T @ p @ bt @ np.linalg.solve(r + bt.T @ p @ bt, bt.T @ p @ at) + q
    assert np.allclose(p, rhs, rtol=1e-9, atol=1e-9 * np.abs(p).max())
    assert np.allclose(p, p.T)
    # Stabilising: the closed loop has every eigenvalue inside the unit circle.
    k = np.linalg.solve(r + bt.T @ p @ bt, bt.T @ p @ at)
    assert np.max(np.abs(np.linalg.eigvals(at - bt @ k))) < 1.0


def test_dare_matches_plain_fixed_point_iteration_on_a_well_conditioned_case() -> None:
    at, bt = _augmented(0.01, 0.3)
    q = np.diag([1.0, 0.0, 0.0, 0.0])
    r = np.array([[1e-2]])
    p = q.copy()
    for _ in range(20000):
        p = at.T @ p @ at - at.T @ p @ bt @ np.linalg.solve(r + bt.T @ p @ bt, bt.T @ p @ at) + q
    assert np.allclose(solve_dare(at, bt, q, r), p, rtol=1e-6)


def test_gains_are_cached_and_hold_a_robot_at_rest() -> None:
    g = preview_gains(DT, ZC, PREVIEW)
    assert preview_gains(DT, ZC, PREVIEW) is g
    assert g.horizon == round(PREVIEW / DT)
    assert g.gd[0] == pytest.approx(-g.gi)
    # At rest on a constant reference the jerk must be zero: Gx[0] = -sum(Gd).
    assert g.gx[0] == pytest.approx(-g.gd.sum(), rel=1e-3)
    # The preview weights fade: the far future matters far less than the near one.
    assert abs(g.gd[-1]) < 1e-3 * np.max(np.abs(g.gd))


def test_bad_parameters_are_refused() -> None:
    with pytest.raises(ValueError):
        preview_gains(0.0, ZC, PREVIEW)
    with pytest.raises(ValueError):
        preview_gains(DT, -1.0, PREVIEW)


def _run(ref: np.ndarray, preview: float = PREVIEW) -> tuple[np.ndarray, np.ndarray]:
    g = preview_gains(DT, ZC, preview)
    n = g.horizon
    pad = np.vstack([ref, np.repeat(ref[-1:], n + 1, axis=0)])
    axes = PreviewAxes(g, tuple(ref[0]))
    com, zmp = [], []
    for k in range(len(ref)):
        axes.step(pad[k], pad[k + 1 : k + 1 + n])
        com.append(axes.com.copy())
        zmp.append(axes.zmp().copy())
    return np.array(com), np.array(zmp)


def _walking_reference(steps: int = 8) -> np.ndarray:
    """Alternating supports at +-5 cm, 5 cm strides: 0.1 s double, 0.4 s single support."""
    knots_t, knots_p = [0.0, 0.5], [(0.0, 0.0), (0.0, 0.0)]
    prev = (0.0, 0.0)
    for i in range(steps):
        sup = (0.05 * i, 0.05 if i % 2 else -0.05)
        t0 = 0.5 + 0.5 * i
        knots_t += [t0, t0 + 0.1, t0 + 0.5]
        knots_p += [prev, sup, sup]
        prev = sup
    end = 0.5 + 0.5 * steps
    knots_t += [end + 0.2, end + 2.0]
    knots_p += [(0.05 * (steps - 1), 0.0), (0.05 * (steps - 1), 0.0)]
    t = np.arange(0.0, end + 2.0, DT)
    kp = np.array(knots_p)
    return np.column_stack([np.interp(t, knots_t, kp[:, 0]), np.interp(t, knots_t, kp[:, 1])])


def test_cart_table_zmp_of_the_planned_com_tracks_the_reference() -> None:
    ref = _walking_reference()
    com, zmp = _run(ref)
    # The ZMP of the state after tick k is p[k+1]; compare with the reference there.
    err = np.abs(zmp[:-1] - ref[1:])
    assert err.max() < 0.02  # m, a few mm except at the double-support corners
    assert np.sqrt(np.mean(err**2)) < 0.005
    # Independent check of eq. (8): ZMP from the COM by finite differences.
    acc = (com[2:] - 2 * com[1:-1] + com[:-2]) / DT**2
    p_fd = com[1:-1] - ZC / GRAVITY * acc
    assert np.abs(p_fd - zmp[1:-1]).max() < 2e-3
    # The COM ends at rest on the final reference.
    assert np.allclose(com[-1], ref[-1], atol=1e-4)


def test_a_short_preview_tracks_worse() -> None:
    ref = _walking_reference()
    _, zmp_long = _run(ref, 1.6)
    _, zmp_short = _run(ref, 0.2)
    e_long = np.abs(zmp_long[:-1] - ref[1:]).max()
    e_short = np.abs(zmp_short[:-1] - ref[1:]).max()
    assert e_short > 2 * e_long
