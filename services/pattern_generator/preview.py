"""ZMP preview control of the cart-table model (Kajita et al., ICRA 2003, Sec. III-IV).

One horizontal axis at a time: state x = (c, dc, ddc) of the COM (m, m/s, m/s^2), input the
COM jerk u (m/s^3), output the cart-table ZMP p = c - z_c/g * ddc (eq. 8). The controller is the
preview servo of Katayama et al. 1985 that Kajita uses (eq. 14-17): an integral of the ZMP error
plus a state feedback plus a weighted sum of the future ZMP reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

GRAVITY = 9.80665  # m/s^2


def cart_table_matrices(dt: float, z_c: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Discrete cart-table model, Kajita 2003 eq. (11): x[k+1] = A x[k] + B u[k], p = C x."""
    a = np.array([[1.0, dt, dt * dt / 2.0], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    b = np.array([[dt**3 / 6.0], [dt * dt / 2.0], [dt]])
    c = np.array([[1.0, 0.0, -z_c / GRAVITY]])
    return a, b, c


def solve_dare(
    a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray, tol: float = 1e-12
) -> np.ndarray:
    """Stabilising solution P of P = A'PA - A'PB (R + B'PB)^-1 B'PA + Q.

    Structure-preserving doubling (Chu et al. 2004): quadratic convergence, no eigenvectors,
    and robust to the tiny R (1e-6) that plain fixed-point iteration converges on slowly.
    """
    n = a.shape[0]
    eye = np.eye(n)
    ak = a.copy()
    gk = b @ np.linalg.solve(r, b.T)
    hk = q.copy()
    for _ in range(200):
        w = np.linalg.inv(eye + gk @ hk)
        a_next = ak @ w @ ak
        g_next = gk + ak @ w @ gk @ ak.T
        h_next = hk + ak.T @ hk @ w @ ak
        done = np.max(np.abs(h_next - hk)) <= tol * max(1.0, np.max(np.abs(h_next)))
        ak, gk, hk = a_next, 0.5 * (g_next + g_next.T), 0.5 * (h_next + h_next.T)
        if done:
            return hk
    raise RuntimeError("Riccati doubling did not converge")


@dataclass(frozen=True)
class PreviewGains:
    """Gains of u[k] = -Gi sum(e) - Gx x[k] - sum_j Gd[j-1] p_ref[k+j], j = 1..N (eq. 14)."""

    dt: float
    z_c: float
    gi: float
    gx: np.ndarray  # (3,)
    gd: np.ndarray  # (N,), weight of p_ref[k+1] .. p_ref[k+N]
    a: np.ndarray
    b: np.ndarray  # (3,)
    c: np.ndarray  # (3,)

    @property
    def horizon(self) -> int:
        """Preview samples (ticks ahead) the gains look at."""
        return int(self.gd.shape[0])


@lru_cache(maxsize=16)
def preview_gains(
    dt: float, z_c: float, preview: float, qe: float = 1.0, r: float = 1e-6
) -> PreviewGains:
    """Preview gains for a sample time dt (s), COM height z_c (m) and a preview time (s).

    Cached per (dt, z_c, preview, qe, r): the Riccati solve costs milliseconds, a tick must not.
    Qx = 0 as in Kajita 2003 (only the ZMP error and the jerk are weighted).
    """
    if not (dt > 0.0 and z_c > 0.0 and preview >= dt):
        raise ValueError(f"bad preview parameters dt={dt} z_c={z_c} preview={preview}")
    a, b, c = cart_table_matrices(dt, z_c)
    # Augmented system on (e, dx) -- Katayama 1985: the integrator of the ZMP error is a state.
    at = np.zeros((4, 4))
    at[0, 0] = 1.0
    at[0, 1:] = (c @ a)[0]
    at[1:, 1:] = a
    bt = np.zeros((4, 1))
    bt[0, 0] = (c @ b)[0, 0]
    bt[1:, :] = b
    qt = np.zeros((4, 4))
    qt[0, 0] = qe
    rt = np.array([[r]])
    p = solve_dare(at, bt, qt, rt)
    s = rt + bt.T @ p @ bt
    k = np.linalg.solve(s, bt.T @ p @ at)  # (1, 4)
    gi = float(k[0, 0])
    gx = k[0, 1:].copy()
    # Preview gains: Gd(1) = -Gi, X(1) = -Ac' P I, Gd(j) = S^-1 B' X(j-1), X(j) = Ac' X(j-1).
    n = max(1, int(round(preview / dt)))
    ac = at - bt @ k
    ivec = np.array([[1.0], [0.0], [0.0], [0.0]])
    x = -ac.T @ p @ ivec
    gd = np.empty(n)
    gd[0] = -gi
    sinv_bt = np.linalg.solve(s, bt.T)
    for j in range(1, n):
        gd[j] = float((sinv_bt @ x)[0, 0])
        x = ac.T @ x
    return PreviewGains(dt, z_c, gi, gx, gd, a, b[:, 0].copy(), c[0].copy())


class PreviewAxes:
    """Preview servo for the two horizontal axes at once (columns x, y).

    State: COM position/velocity/acceleration per axis and the summed ZMP error (eq. 14).
    No clock: each call to `step` advances one gains.dt.
    """

    def __init__(self, gains: PreviewGains, com_xy: tuple[float, float]) -> None:
        self.gains = gains
        self.state = np.zeros((3, 2))  # rows c, dc, ddc; columns x, y (world, m)
        self.state[0] = com_xy
        self.err_sum = np.zeros(2)
        self._gi = gains.gi
        self._gx = np.asarray(gains.gx)
        self._gd = np.asarray(gains.gd)
        self._a = gains.a
        self._b = gains.b[:, None]  # (3, 1): broadcasts against the (2,) jerk
        self._c = gains.c

    @property
    def com(self) -> np.ndarray:
        """COM position (x, y), m, world."""
        return self.state[0]

    @property
    def com_vel(self) -> np.ndarray:
        """COM velocity (x, y), m/s, world."""
        return self.state[1]

    def zmp(self) -> np.ndarray:
        """Cart-table ZMP of the current state, eq. (8) (m, world)."""
        return self.gains.c @ self.state

    def step(self, ref_now: np.ndarray, ref_future: np.ndarray) -> np.ndarray:
        """Advance one dt. ref_now: p_ref[k] (2,); ref_future: p_ref[k+1..k+N] (N, 2).

        Returns the jerk applied (2,), m/s^3.
        """
        self.err_sum += self._c @ self.state - ref_now
        u = -self._gi * self.err_sum - self._gx @ self.state - self._gd @ ref_future
        self.state = self._a @ self.state + self._b * u
        return u

    def transform(
        self, rot: float, before: tuple[float, float], after: tuple[float, float]
    ) -> None:
        """Move the COM state rigidly: rotate by `rot` (rad) about `before`, then carry `before`
        to `after` -- the re-anchoring at touchdown (positions rotate about the anchor,
        velocities and accelerations only rotate)."""
        cr, sr = math.cos(rot), math.sin(rot)
        m = np.array([[cr, -sr], [sr, cr]])
        rel = self.state[0] - np.asarray(before)
        self.state[0] = np.asarray(after) + m @ rel
        self.state[1] = m @ self.state[1]
        self.state[2] = m @ self.state[2]
        self.err_sum = m @ self.err_sum
