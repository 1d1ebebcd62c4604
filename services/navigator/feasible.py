"""The feasible landing area along a rail: the largest s of eq. (22).

Along the rail, the stepping foot's pose in the support foot's frame is

    x(s), y(s) = a + b s + A cos(beta0 + w s) + B sin(beta0 + w s)      (from (14)-(19))
    theta(s)   = c + w s                                                (linear, then wrapped)

with |w| <= pi. Each box face is solved exactly: the critical points of a + b s + M cos(.) are
closed form (asin), between them the function is monotone, so each face crossing is one
bracketed root, refined to 1e-13 in s. The feasible set is the intersection of the three
coordinate sets, a union of intervals (not necessarily one, NOTES.md). The foot-overlap test
is not of that form; it is sampled on the feasible intervals and its boundary bisected.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from services.navigator.geometry import TAU, Pose2, relative_pose, rotate, side_sign
from services.navigator.overlap import FootOverlap
from services.navigator.params import LandingArea, NavigatorParams
from services.navigator.rail import VirtualRail

Interval = tuple[float, float]

ROOT_TOL = 1e-13
OVERLAP_SAMPLES = 64  # rail samples for the overlap search: clear islands under 1/64 are missed
OVERLAP_TOL = 1e-10


def _bracketed_root(
    f: Callable[[float], float], df: Callable[[float], float], lo: float, hi: float, f_lo: float
) -> float:
    """Root of a monotone f on [lo, hi] with a sign change: Newton, kept inside the bracket
    (bisection where a Newton step would leave it)."""
    if f_lo == 0.0:
        return lo
    rising = f_lo < 0.0
    s = 0.5 * (lo + hi)
    for _ in range(100):
        value = f(s)
        if value == 0.0:
            return s
        if (value < 0.0) == rising:
            lo = s
        else:
            hi = s
        slope = df(s)
        newton = s - value / slope if slope != 0.0 else s
        if abs(newton - s) <= ROOT_TOL or hi - lo <= ROOT_TOL:
            return min(max(newton, lo), hi)
        s = newton if lo < newton < hi else 0.5 * (lo + hi)
    return s


def _critical_points(b: float, m: float, phase0: float, w: float) -> list[float]:
    """s in (0, 1) where d/ds [b s + m cos(phase0 + w s)] = b - m w sin(phase0 + w s) = 0."""
    slope_amplitude = m * w
    if slope_amplitude == 0.0:
        return []
    ratio = b / slope_amplitude
    if abs(ratio) > 1.0:
        return []
    base = math.asin(ratio)
    lo_phase, hi_phase = sorted((phase0, phase0 + w))
    points = []
    for root in (base, math.pi - base):
        k = math.ceil((lo_phase - root) / TAU)
        while root + k * TAU <= hi_phase:
            s = (root + k * TAU - phase0) / w
            if 0.0 < s < 1.0:
                points.append(s)
            k += 1
    return sorted(points)


def sinusoid_band(
    a: float, b: float, m: float, phase0: float, w: float, lo: float, hi: float
) -> list[Interval]:
    """{s in [0, 1] : lo <= a + b s + m cos(phase0 + w s) <= hi} as sorted intervals."""

    def g(s: float) -> float:
        return a + b * s + m * math.cos(phase0 + w * s)

    def dg(s: float) -> float:
        return b - m * w * math.sin(phase0 + w * s)

    knots = [0.0, *_critical_points(b, m, phase0, w), 1.0]
    intervals: list[Interval] = []
    g_a = g(0.0)
    for s_a, s_b in zip(knots[:-1], knots[1:], strict=True):
        g_b = g(s_b)
        piece = _monotone_band(g, dg, s_a, s_b, g_a, g_b, lo, hi)
        if piece is not None:
            if intervals and piece[0] - intervals[-1][1] <= ROOT_TOL:
                intervals[-1] = (intervals[-1][0], piece[1])
            else:
                intervals.append(piece)
        g_a = g_b
    return intervals


def _monotone_band(
    g: Callable[[float], float], dg: Callable[[float], float], s_a: float, s_b: float, g_a: float, g_b: float,
    lo: float, hi: float,
) -> Interval | None:
    increasing = g_b >= g_a
    g_min, g_max = (g_a, g_b) if increasing else (g_b, g_a)
    if g_max < lo or g_min > hi:
        return None
    # where g enters the band (crossing lo if increasing, hi if decreasing) and where it leaves
    if increasing:
        start = s_a if g_a >= lo else _bracketed_root(lambda s: g(s) - lo, dg, s_a, s_b, g_a - lo)
        end = s_b if g_b <= hi else _bracketed_root(lambda s: g(s) - hi, dg, s_a, s_b, g_a - hi)
    else:
        start = s_a if g_a <= hi else _bracketed_root(lambda s: g(s) - hi, dg, s_a, s_b, g_a - hi)
        end = s_b if g_b >= lo else _bracketed_root(lambda s: g(s) - lo, dg, s_a, s_b, g_a - lo)
    return (start, end) if start <= end else None


def linear_wrapped_band(c: float, w: float, lo: float, hi: float) -> list[Interval]:
    """{s in [0, 1] : wrap(c + w s) in [lo, hi]} with [lo, hi] within [-pi, pi]."""
    if w == 0.0:
        return [(0.0, 1.0)] if _wrapped_in(c, lo, hi) else []
    v0, v1 = sorted((c, c + w))
    intervals = []
    k = math.floor((v0 - hi) / TAU)
    while lo + k * TAU <= v1:
        s_lo, s_hi = sorted(((lo + k * TAU - c) / w, (hi + k * TAU - c) / w))
        s_lo, s_hi = max(s_lo, 0.0), min(s_hi, 1.0)
        if s_lo <= s_hi:
            intervals.append((s_lo, s_hi))
        k += 1
    return sorted(intervals)


def _wrapped_in(angle: float, lo: float, hi: float) -> bool:
    k = math.floor((angle - lo) / TAU)
    return angle - k * TAU <= hi


def intersect(a: list[Interval], b: list[Interval]) -> list[Interval]:
    out, i, j = [], 0, 0
    while i < len(a) and j < len(b):
        lo, hi = max(a[i][0], b[j][0]), min(a[i][1], b[j][1])
        if lo <= hi:
            out.append((lo, hi))
        if a[i][1] < b[j][1]:
            i += 1
        else:
            j += 1
    return out


def box_feasible_intervals(
    rail: VirtualRail, side: str, support: Pose2, area: LandingArea, params: NavigatorParams
) -> list[Interval]:
    """s in [0, 1] where the rail foot of `side` lies in the box of the support foot (22)."""
    sign = side_sign(side)  # the right foot's area is the mirror (x, -y, -theta)
    start, turn = rail.start, rail.turn
    ux, uy = rotate(-support.theta, start.x - support.x, start.y - support.y)
    vx, vy = rotate(-support.theta, rail.goal.x - start.x, rail.goal.y - start.y)
    beta0 = start.theta - support.theta
    px, py = params.p_fc
    # sign * R(beta) p_fc written as m cos(beta + phi): x gets (px, -py), y gets (py, px)
    mx, phx = math.hypot(px, py), math.atan2(py, px)
    x_set = sinusoid_band(ux, vx, sign * mx, beta0 + phx, turn, *area.x)
    if not x_set:
        return []
    # mirrored y: sign * (uy + s vy) + (py cos beta + px sin beta)
    y_set = sinusoid_band(sign * uy, sign * vy, mx, beta0 - math.atan2(px, py), turn, *area.y)
    xy_set = intersect(x_set, y_set)
    if not xy_set:
        return []
    theta_set = linear_wrapped_band(sign * beta0 + params.theta_fb, sign * turn, *area.theta)
    return intersect(xy_set, theta_set)


def largest_feasible_s(
    rail: VirtualRail, side: str, support: Pose2, params: NavigatorParams,
    overlap: FootOverlap | None,
) -> float | None:
    """Eq. (22): the largest s whose rail foot is feasible w.r.t. the support foot, or None."""
    area = params.landing_area
    intervals = [(0.0, 1.0)] if area is None else box_feasible_intervals(
        rail, side, support, area, params
    )
    if overlap is None:
        return intervals[-1][1] if intervals else None

    def clear(s: float) -> bool:
        foot = rail.foot(side, s, params.p_fc, params.theta_fb)
        return not overlap.overlaps_relative(relative_pose(foot, support))

    for lo, hi in reversed(intervals):
        if clear(hi):
            return hi
        s_bad = hi
        n = max(1, math.ceil((hi - lo) * OVERLAP_SAMPLES))
        for k in range(n - 1, -1, -1):
            s = lo + (hi - lo) * k / n
            if clear(s):
                return _bisect_boundary(clear, s, s_bad)
            s_bad = s
    return None


def _bisect_boundary(clear: Callable[[float], bool], s_ok: float, s_bad: float) -> float:
    while s_bad - s_ok > OVERLAP_TOL:
        mid = 0.5 * (s_ok + s_bad)
        if clear(mid):
            s_ok = mid
        else:
            s_bad = mid
    return s_ok
