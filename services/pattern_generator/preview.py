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
    """Preview servo for the two horizontal axes at once (x, y; world, m).

    State: COM position/velocity/acceleration per axis and the summed ZMP error (eq. 14).
    No clock: each call to `step` advances one gains.dt. The state is kept as plain floats
    (one 3-vector per axis): on 3x2 arrays NumPy's per-call cost is most of a tick's; only the
    preview sum over the N future references is a NumPy dot.
    """

    def __init__(self, gains: PreviewGains, com_xy: tuple[float, float]) -> None:
        self.gains = gains
        self._x = (float(com_xy[0]), 0.0, 0.0)  # c, dc, ddc along x (m, m/s, m/s^2)
        self._y = (float(com_xy[1]), 0.0, 0.0)
        self._err = (0.0, 0.0)  # summed ZMP error (m)
        self._gi = float(gains.gi)
        self._gx = tuple(float(v) for v in gains.gx)
        self._gd = np.asarray(gains.gd)
        self._a = tuple(float(v) for v in np.asarray(gains.a).ravel())
        self._b = tuple(float(v) for v in gains.b)
        self._c = tuple(float(v) for v in gains.c)

    @property
    def state(self) -> np.ndarray:
        """(3, 2): rows c, dc, ddc (m, m/s, m/s^2); columns x, y (world). A copy."""
        return np.array([self._x, self._y]).T

    @property
    def err_sum(self) -> np.ndarray:
        """Summed ZMP error (x, y), m. A copy."""
        return np.array(self._err)

    @property
    def com(self) -> np.ndarray:
        """COM position (x, y), m, world."""
        return np.array((self._x[0], self._y[0]))

    @property
    def com_vel(self) -> np.ndarray:
        """COM velocity (x, y), m/s, world."""
        return np.array((self._x[1], self._y[1]))

    def com_xy(self) -> tuple[float, float, float, float]:
        """COM position and velocity as floats: (x, y, vx, vy), m and m/s, world."""
        return self._x[0], self._y[0], self._x[1], self._y[1]

    def zmp(self) -> np.ndarray:
        """Cart-table ZMP of the current state, eq. (8) (m, world)."""
        return np.array(self.zmp_xy())

    def zmp_xy(self) -> tuple[float, float]:
        """`zmp` as floats (x, y), m, world: p = C x, eq. (8)."""
        c0, c1, c2 = self._c
        x, y = self._x, self._y
        return c0 * x[0] + c1 * x[1] + c2 * x[2], c0 * y[0] + c1 * y[1] + c2 * y[2]

    def step(
        self, ref_now: tuple[float, float] | np.ndarray, ref_future: np.ndarray
    ) -> tuple[float, float]:
        """Advance one dt. ref_now: p_ref[k] (x, y); ref_future: p_ref[k+1..k+N] (N, 2), m.

        Returns the jerk applied (x, y), m/s^3.
        """
        preview_x, preview_y = (self._gd @ ref_future).tolist()
        return self.step_previewed(float(ref_now[0]), float(ref_now[1]), preview_x, preview_y)

    def step_previewed(
        self, ref_x: float, ref_y: float, preview_x: float, preview_y: float
    ) -> tuple[float, float]:
        """`step` with the preview sum given: ref_x, ref_y: p_ref[k] (m); preview_x, preview_y:
        sum_{j=1..N} Gd[j-1] p_ref[k+j] (m) per axis (see `ZmpReference.preview_terms`).

        Returns the jerk applied (x, y), m/s^3.
        """
        c0, c1, c2 = self._c
        g0, g1, g2 = self._gx
        gi = self._gi
        a0, a1, a2, a3, a4, a5, a6, a7, a8 = self._a
        b0, b1, b2 = self._b
        (x0, x1, x2), (y0, y1, y2) = self._x, self._y
        ex, ey = self._err
        # The summed ZMP error with p = C x, eq. (8); the jerk of eq. (14).
        ex += (c0 * x0 + c1 * x1 + c2 * x2) - ref_x
        ey += (c0 * y0 + c1 * y1 + c2 * y2) - ref_y
        self._err = (ex, ey)
        ux = -gi * ex - (g0 * x0 + g1 * x1 + g2 * x2) - preview_x
        uy = -gi * ey - (g0 * y0 + g1 * y1 + g2 * y2) - preview_y
        # x[k+1] = A x[k] + B u[k], eq. (11), per axis.
        self._x = (
            (a0 * x0 + a1 * x1 + a2 * x2) + b0 * ux,
            (a3 * x0 + a4 * x1 + a5 * x2) + b1 * ux,
            (a6 * x0 + a7 * x1 + a8 * x2) + b2 * ux,
        )
        self._y = (
            (a0 * y0 + a1 * y1 + a2 * y2) + b0 * uy,
            (a3 * y0 + a4 * y1 + a5 * y2) + b1 * uy,
            (a6 * y0 + a7 * y1 + a8 * y2) + b2 * uy,
        )
        return ux, uy

    def transform(
        self, rot: float, before: tuple[float, float], after: tuple[float, float]
    ) -> None:
        """Move the COM state rigidly: rotate by `rot` (rad) about `before`, then carry `before`
        to `after` -- the re-anchoring at touchdown (positions rotate about the anchor,
        velocities and accelerations only rotate)."""
        cr, sr = math.cos(rot), math.sin(rot)
        (x0, x1, x2), (y0, y1, y2) = self._x, self._y
        rx, ry = x0 - before[0], y0 - before[1]
        self._x = (after[0] + (cr * rx - sr * ry), cr * x1 - sr * y1, cr * x2 - sr * y2)
        self._y = (after[1] + (sr * rx + cr * ry), sr * x1 + cr * y1, sr * x2 + cr * y2)
        ex, ey = self._err
        self._err = (cr * ex - sr * ey, sr * ex + cr * ey)
