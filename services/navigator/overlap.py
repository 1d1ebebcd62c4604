"""Foot-overlap test of the two sole rectangles, with pymunk's polygon collision."""

from __future__ import annotations

import math

import pymunk

from services.navigator.geometry import Pose2
from services.navigator.params import FootShape

# Soles may touch along an edge; only a penetration deeper than this is an overlap (m).
PENETRATION_TOL = 1e-9


class FootOverlap:
    """Whether a foot placed at one pose would overlap the other foot's sole.

    Holds one pymunk space with the support sole in it and a probe sole that is moved and
    queried; not shared between threads.
    """

    def __init__(self, foot: FootShape) -> None:
        self.foot = foot
        self._circumdiameter = math.hypot(foot.length, foot.width)
        self._space = pymunk.Space()
        self._support_body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        self._support = pymunk.Poly.create_box(self._support_body, (foot.length, foot.width))
        self._space.add(self._support_body, self._support)
        self._probe_body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        self._probe = pymunk.Poly.create_box(self._probe_body, (foot.length, foot.width))

    def overlaps(self, foot: Pose2, other: Pose2) -> bool:
        if math.hypot(foot.x - other.x, foot.y - other.y) >= self._circumdiameter:
            return False  # the circumscribed circles are apart: no query needed
        self._support_body.position = (other.x, other.y)
        self._support_body.angle = other.theta
        self._space.reindex_shapes_for_body(self._support_body)
        self._probe_body.position = (foot.x, foot.y)
        self._probe_body.angle = foot.theta
        self._probe.cache_bb()
        for hit in self._space.shape_query(self._probe):
            if any(p.distance < -PENETRATION_TOL for p in hit.contact_point_set.points):
                return True
        return False
