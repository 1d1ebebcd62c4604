"""ZMP reference from footsteps: piecewise linear in time, sampled on the tick grid.

Single support: the ZMP sits on the support foot. Double support: it moves linearly from the
previous support to the next one. After the last known step it moves to the midpoint of the
feet and stays (standing), which is also how a preview longer than the plan is padded.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from planar import Pose2


def support_point(foot: Pose2, side: str, offset: tuple[float, float]) -> tuple[float, float]:
    """ZMP target of a support foot: `offset` (forward, inward) m in the sole frame."""
    inward = -offset[1] if side == "left" else offset[1]
    c, s = math.cos(foot.theta), math.sin(foot.theta)
    return foot.x + c * offset[0] - s * inward, foot.y + s * offset[0] + c * inward


class ZmpReference:
    """Piecewise-linear ZMP reference over absolute ticks (world, m); held outside the knots."""

    def __init__(self, ticks: Sequence[float], points: Sequence[Sequence[float]]) -> None:
        t = np.asarray(ticks, dtype=float)
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        if t.ndim != 1 or t.shape[0] != p.shape[0] or t.shape[0] == 0:
            raise ValueError("ticks and points must have the same non-zero length")
        if np.any(np.diff(t) < 0.0):
            raise ValueError("ticks must be non-decreasing")
        self.ticks = t
        self.points = p
        self._cache_k0 = 0
        self._cache = np.empty((0, 2))
        self._terms_k0 = 0
        self._terms: list[list[float]] = []
        self._terms_weights: np.ndarray | None = None

    def at(self, k: float) -> np.ndarray:
        """Reference at tick k, (2,)."""
        t, p = self.ticks, self.points
        return np.array([np.interp(k, t, p[:, 0]), np.interp(k, t, p[:, 1])])

    def window(self, k0: int, n: int, ahead: int = 200) -> np.ndarray:
        """References at ticks k0 .. k0+n-1, (n, 2); a read-only view.

        Sampled `ahead` ticks further than asked and cached: the preview asks for a window
        sliding by one tick every tick, and the reference is rebuilt only at step events.
        """
        lo = k0 - self._cache_k0
        if lo < 0 or lo + n > self._cache.shape[0]:
            m = n + ahead
            ks = np.arange(k0, k0 + m, dtype=float)
            cache = np.empty((m, 2))
            cache[:, 0] = np.interp(ks, self.ticks, self.points[:, 0])
            cache[:, 1] = np.interp(ks, self.ticks, self.points[:, 1])
            cache.flags.writeable = False
            self._cache_k0, self._cache, lo = k0, cache, 0
        return self._cache[lo : lo + n]

    def preview_terms(self, k: int, weights: np.ndarray, block: int = 48) -> list[float]:
        """[p_ref[k] x, y, sum_{j=1..N} weights[j-1] p_ref[k+j] x, y] (m), N = len(weights):
        the reference now and the preview sum of Kajita 2003 eq. (14) for tick k.

        Worked out for `block` ticks at once (one matrix product over the sliding windows)
        and cached, as the preview asks tick after tick and the reference is rebuilt only at
        step events; the sums are those of `weights @ window(k + 1, N)` up to rounding.
        """
        lo = k - self._terms_k0
        if weights is not self._terms_weights or lo < 0 or lo >= len(self._terms):
            n = weights.shape[0]
            ref = self.window(k, block + n)
            sums = sliding_window_view(ref[1:], n, axis=0) @ weights  # (block, 2)
            self._terms = np.hstack((ref[:block], sums)).tolist()
            self._terms_k0, self._terms_weights, lo = k, weights, 0
        return self._terms[lo]
