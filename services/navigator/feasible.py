"""The feasible landing area along a rail: the largest s of eq. (22).

Along the rail, the stepping foot's pose in the support foot's frame is

    x(s), y(s) = a + b s + A cos(beta0 + w s) + B sin(beta0 + w s)      (from (14)-(19))
    theta(s)   = c + w s                                                (linear, then wrapped)

with |w| <= pi. Each box face is solved exactly: the critical points of a + b s + M cos(.) are
closed form (asin), between them the function is monotone, so each face crossing is one
bracketed root, refined to 1e-13 in s (to 1e-13 m on rails longer than 1 m). The feasible set
is the intersection of the three coordinate sets, a union of intervals (not necessarily one,
NOTES.md). The foot-overlap test is not of that form; it is sampled on the feasible intervals
and its boundary bisected.
"""

from __future__ import annotations

import math

from planar import TAU, Pose2, relative_pose, rotate, side_sign
from services.navigator.overlap import FootOverlap
from services.navigator.params import LandingArea, NavigatorParams
from services.navigator.rail import VirtualRail

Interval = tuple[float, float]

# Tolerances in s, for rails up to 1 m long (m of foot motion per unit s); on longer rails the
# same lengths along the rail, so a rail of 1e8 m is solved as finely as one of 1 m.
ROOT_TOL = 1e-13
OVERLAP_SAMPLES = 64  # rail samples for the overlap search: clear islands under 1/64 are missed
OVERLAP_TOL = 1e-7  # in s: well under a micrometre of a step


def s_tolerance(tol: float, speed: float) -> float:
    """A tolerance in s: `tol` on rails whose foot moves up to 1 m per unit s, else `tol` m."""
    return tol / max(1.0, speed)


class Sinusoid:
    """g(s) = a + b s + m cos(phase0 + w s): one coordinate of the rail foot, support frame."""

    __slots__ = ("a", "b", "m", "phase0", "tol", "w")

    def __init__(
        self, a: float, b: float, m: float, phase0: float, w: float, tol: float = ROOT_TOL
    ) -> None:
        """tol: how finely (in s) face crossings are solved."""
        self.a, self.b, self.m, self.phase0, self.w = a, b, m, phase0, w
        self.tol = tol

    def value(self, s: float) -> float:
        """a + b s + m cos(phase0 + w s) at ``s`` (the path parameter)."""
        return self.a + self.b * s + self.m * math.cos(self.phase0 + self.w * s)

    def slope(self, s: float) -> float:
        """d value / ds at ``s``."""
        return self.b - self.m * self.w * math.sin(self.phase0 + self.w * s)

    def critical_points(self, s_lo: float, s_hi: float) -> list[float]:
        """s in (s_lo, s_hi) where the slope b - m w sin(phase0 + w s) vanishes (closed form)."""
        slope_amplitude = self.m * self.w
        if slope_amplitude == 0.0:
            return []
        ratio = self.b / slope_amplitude
        if abs(ratio) > 1.0:
            return []
        base = math.asin(ratio)
        w, phase0 = self.w, self.phase0
        lo_phase, hi_phase = sorted((phase0 + w * s_lo, phase0 + w * s_hi))
        points = []
        for root in (base, math.pi - base):
            k = math.ceil((lo_phase - root) / TAU)
            while root + k * TAU <= hi_phase:
                s = (root + k * TAU - phase0) / w
                if s_lo < s < s_hi:
                    points.append(s)
                k += 1
        points.sort()
        return points

    def crossing(self, level: float, lo: float, hi: float, f_lo: float) -> float:
        """s in [lo, hi] where g = level, g monotone there with g(lo) - level = f_lo and a sign
        change: Newton kept inside the bracket, bisection where it would leave it."""
        if f_lo == 0.0:
            return lo
        rising = f_lo < 0.0
        s = 0.5 * (lo + hi)
        for _ in range(100):
            value = self.value(s) - level
            if value == 0.0:
                return s
            if (value < 0.0) == rising:
                lo = s
            else:
                hi = s
            slope = self.slope(s)
            newton = s - value / slope if slope != 0.0 else s
            if abs(newton - s) <= self.tol or hi - lo <= self.tol:
                return min(max(newton, lo), hi)
            s = newton if lo < newton < hi else 0.5 * (lo + hi)
        return s

    def band(self, lo: float, hi: float, s_lo: float = 0.0, s_hi: float = 1.0) -> list[Interval]:
        """{s in [s_lo, s_hi] : lo <= g(s) <= hi} as sorted intervals."""
        knots = [s_lo, *self.critical_points(s_lo, s_hi), s_hi]
        intervals: list[Interval] = []
        g_a = self.value(s_lo)
        for s_a, s_b in zip(knots[:-1], knots[1:], strict=True):
            g_b = self.value(s_b)
            piece = self._monotone_band(s_a, s_b, g_a, g_b, lo, hi)
            if piece is not None:
                if intervals and piece[0] - intervals[-1][1] <= self.tol:
                    intervals[-1] = (intervals[-1][0], piece[1])
                else:
                    intervals.append(piece)
            g_a = g_b
        return intervals

    def _monotone_band(
        self, s_a: float, s_b: float, g_a: float, g_b: float, lo: float, hi: float
    ) -> Interval | None:
        increasing = g_b >= g_a
        g_min, g_max = (g_a, g_b) if increasing else (g_b, g_a)
        if g_max < lo or g_min > hi:
            return None
        # enter the band through lo when rising, through hi when falling; leave by the other
        enter, leave = (lo, hi) if increasing else (hi, lo)
        inside_at_a = (g_a >= lo) if increasing else (g_a <= hi)
        inside_at_b = (g_b <= hi) if increasing else (g_b >= lo)
        start = s_a if inside_at_a else self.crossing(enter, s_a, s_b, g_a - enter)
        end = s_b if inside_at_b else self.crossing(leave, s_a, s_b, g_a - leave)
        return (start, end) if start <= end else None


def sinusoid_band(
    a: float, b: float, m: float, phase0: float, w: float, lo: float, hi: float
) -> list[Interval]:
    """{s in [0, 1] : lo <= a + b s + m cos(phase0 + w s) <= hi} as sorted intervals."""
    return Sinusoid(a, b, m, phase0, w).band(lo, hi)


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
    """The intersection of two sorted lists of disjoint closed intervals of s."""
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
    theta_set = linear_wrapped_band(sign * beta0 + params.theta_fb, sign * turn, *area.theta)
    if not theta_set:
        return []
    s_lo, s_hi = theta_set[0][0], theta_set[-1][1]  # solve x and y only where yaw may pass
    # sign * R(beta) p_fc written as m cos(beta + phi): x gets (px, -py), y gets (py, px)
    amplitude = math.hypot(px, py)
    tol = s_tolerance(ROOT_TOL, math.hypot(vx, vy) + abs(turn) * amplitude)
    x = Sinusoid(ux, vx, sign * amplitude, beta0 + math.atan2(py, px), turn, tol)
    feasible = intersect(theta_set, x.band(*area.x, s_lo, s_hi))
    if not feasible:
        return []
    # mirrored y: sign * (uy + s vy) + (py cos beta + px sin beta)
    y = Sinusoid(sign * uy, sign * vy, amplitude, beta0 - math.atan2(px, py), turn, tol)
    return intersect(feasible, y.band(*area.y, feasible[0][0], feasible[-1][1]))


def largest_feasible_s(
    rail: VirtualRail,
    side: str,
    support: Pose2,
    params: NavigatorParams,
    overlap: FootOverlap | None,
) -> float | None:
    """Eq. (22): the largest s whose rail foot is feasible w.r.t. the support foot, or None."""
    area = params.landing_area
    search = None if overlap is None else _OverlapSearch(rail, side, support, params, overlap)
    if area is None:
        intervals = [(0.0, 1.0)]
    else:
        if _rail_end_in_box(rail, side, support, area, params) and (
            search is None or search.depth(1.0) == 0.0
        ):
            return 1.0  # the common last steps: the target's own canonical foot is reachable
        intervals = box_feasible_intervals(rail, side, support, area, params)
    if search is None:
        return intervals[-1][1] if intervals else None
    for lo, hi in reversed(intervals):
        s = search.largest_clear(lo, hi)
        if s is not None:
            return s
    return None


def _rail_end_in_box(
    rail: VirtualRail, side: str, support: Pose2, area: LandingArea, params: NavigatorParams
) -> bool:
    foot = rail.foot(side, 1.0, params.p_fc, params.theta_fb)
    seen = relative_pose(foot, support)
    if side == "right":
        seen = Pose2(seen.x, -seen.y, -seen.theta)
    return area.contains(seen, 0.0)


class _OverlapSearch:
    """The largest s of an interval whose rail foot clears the support sole.

    An overlapping sample with penetration depth d proves every s within d / L of it overlaps
    too, L bounding how fast (m per unit s) any sole point moves along the rail in the support
    frame; so the scan skips what is proven, steps at most 1 / OVERLAP_SAMPLES (and a quarter of
    a short interval) otherwise, and bisects the first clear bracket to OVERLAP_TOL.
    """

    def __init__(
        self,
        rail: VirtualRail,
        side: str,
        support: Pose2,
        params: NavigatorParams,
        overlap: FootOverlap,
    ) -> None:
        self.rail, self.side, self.support, self.params, self.overlap = (
            rail,
            side,
            support,
            params,
            overlap,
        )
        foot = overlap.foot
        turn = abs(rail.turn)
        travel = math.hypot(rail.goal.x - rail.start.x, rail.goal.y - rail.start.y)
        reach = math.hypot(*params.p_fc) + 0.5 * math.hypot(foot.length, foot.width)
        self.speed = travel + turn * reach
        self.s_tol = s_tolerance(OVERLAP_TOL, self.speed)

    def depth(self, s: float) -> float:
        """Penetration (m) of the rail foot at rail parameter ``s`` into the support sole, in the
        support foot's frame (0 when clear)."""
        foot = self.rail.foot(self.side, s, self.params.p_fc, self.params.theta_fb)
        return self.overlap.penetration(relative_pose(foot, self.support))

    def proven_overlap(self, depth: float) -> float:
        """The span of s (depth / speed) around a sample of penetration ``depth`` (m) that surely
        overlaps too; infinite for a rail that does not move the foot."""
        return depth / self.speed if self.speed > 0.0 else math.inf

    def largest_clear(self, lo: float, hi: float) -> float | None:
        """The largest s in [lo, hi] whose rail foot clears the support sole (to ``s_tol``), None
        if the scan finds none."""
        s, s_bad = hi, None
        while True:
            depth = self.depth(s)
            if depth == 0.0:
                return s if s_bad is None else self._bisect(s, s_bad)
            proven = self.proven_overlap(depth)  # (s - proven, s] overlaps
            s_bad = s - proven
            if s_bad < lo:
                return None
            s = max(lo, s - max(proven, min(1.0 / OVERLAP_SAMPLES, 0.25 * (hi - lo))))

    def _bisect(self, s_ok: float, s_bad: float) -> float:
        while s_bad - s_ok > self.s_tol:
            mid = 0.5 * (s_ok + s_bad)
            depth = self.depth(mid)
            if depth == 0.0:
                s_ok = mid
            else:
                s_bad = max(s_ok, mid - self.proven_overlap(depth))
        return s_ok
