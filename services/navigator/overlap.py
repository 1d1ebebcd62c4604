"""Foot-overlap test of the two sole rectangles, with pymunk's polygon collision."""

from __future__ import annotations

import math

import pymunk

from planar import Pose2, compose, relative_pose
from services.navigator.params import FootShape

# Soles may touch along an edge; only a penetration deeper than this is an overlap (m).
PENETRATION_TOL = 1e-9


class FootOverlap:
    """Whether a foot at one pose would overlap the other foot's sole.

    The support sole sits at the origin of a pymunk space and the probe sole is placed at the
    foot's pose relative to it, so one query costs one body update. Not thread-safe.
    """

    def __init__(self, foot: FootShape) -> None:
        self.foot = foot
        self._clear_beyond = math.hypot(foot.length, foot.width)  # circumcircles apart
        self._overlap_within = min(foot.length, foot.width)  # incircles overlap
        self._space = pymunk.Space()
        support = pymunk.Poly.create_box(self._space.static_body, (foot.length, foot.width))
        self._space.add(support)
        self._probe_body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        self._probe = pymunk.Poly.create_box(self._probe_body, (foot.length, foot.width))

    def overlaps(self, foot: Pose2, other: Pose2) -> bool:
        """True when the soles at ``foot`` and ``other`` (world poses) overlap."""
        return self.overlaps_relative(relative_pose(foot, other))

    def overlaps_relative(self, foot_in_other: Pose2) -> bool:
        """`foot_in_other`: the foot's pose in the other foot's frame (m, rad)."""
        return self.penetration(foot_in_other) > 0.0

    def penetration(self, foot_in_other: Pose2) -> float:
        """0 when the soles are apart or touch; otherwise a lower bound (m) on how far the
        foot must move to clear the other (exact where pymunk is asked: its SAT depth)."""
        x, y, theta = foot_in_other
        centre_distance = math.hypot(x, y)
        if centre_distance >= self._clear_beyond:
            return 0.0
        if centre_distance < self._overlap_within:
            return self._overlap_within - centre_distance  # the incircles alone overlap this much
        if self._apart_along_support_axes(x, y, theta):
            return 0.0
        self._probe_body.position = (x, y)
        self._probe_body.angle = theta
        self._probe.cache_bb()
        depth = 0.0
        for hit in self._space.shape_query(self._probe):
            for point in hit.contact_point_set.points:
                depth = max(depth, -point.distance)
        return depth if depth > PENETRATION_TOL else 0.0

    def gap(self, foot_in_other: Pose2) -> float:
        """Clearance (m) between the soles: their distance when apart, 0 when they touch, minus
        the penetration depth when they overlap. `foot_in_other` as for `penetration`."""
        depth = self.penetration(foot_in_other)
        if depth > 0.0:
            return -depth
        # Disjoint convex polygons: the nearest points include a corner of one of them.
        x, y, theta = foot_in_other
        frame = Pose2(x, y, theta)
        corners = [
            (sx * 0.5 * self.foot.length, sy * 0.5 * self.foot.width)
            for sx in (-1.0, 1.0)
            for sy in (-1.0, 1.0)
        ]
        probe_corners = [compose(frame, (cx, cy, 0.0)) for cx, cy in corners]
        support_corners = [relative_pose((cx, cy, 0.0), frame) for cx, cy in corners]
        return min(self._to_sole(c.x, c.y) for c in (*probe_corners, *support_corners))

    def _to_sole(self, x: float, y: float) -> float:
        """Distance (m) from a point to the sole rectangle centred at the origin."""
        dx = max(abs(x) - 0.5 * self.foot.length, 0.0)
        dy = max(abs(y) - 0.5 * self.foot.width, 0.0)
        return math.hypot(dx, dy)

    def _apart_along_support_axes(self, x: float, y: float, theta: float) -> bool:
        """Separating-axis test on the support sole's own two axes only: a sufficient condition
        for clearance that settles side-by-side feet without a pymunk query."""
        half_l, half_w = 0.5 * self.foot.length, 0.5 * self.foot.width
        c, s = abs(math.cos(theta)), abs(math.sin(theta))
        reach_x = half_l * c + half_w * s
        reach_y = half_l * s + half_w * c
        return abs(x) - reach_x >= half_l or abs(y) - reach_y >= half_w
