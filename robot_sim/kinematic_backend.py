"""A light, exact backend for fast tests: no dynamics, joints go exactly to their targets.

The pelvis is placed so the support sole (the lower one) stays where it was in world; everything
else follows by forward kinematics. The COP is a quasi-static estimate: the COM's ground
projection, clamped to the support sole in single support.
"""

from __future__ import annotations

import numpy as np

from planar import Pose2
from robot_sim import model
from robot_sim.backend import Contacts, MeasuringBackend, Observation, _frozen, is_fallen
from robot_sim.kinematics import (
    com_in_world,
    leg_fk,
    leg_link_frames,
    rpy_of,
    solve_whole_body,
    standing_target,
    yaw_of,
)
from schemas.rates import JOINT_COMMAND_PERIOD_S

_IDENTITY = np.eye(3)
_ORIGIN = np.zeros(3)


class KinematicBackend(MeasuringBackend):
    """Kinematic stand-in for the simulator with the same Observation as PyBulletBackend."""

    name = "kinematic"

    def __init__(self, contact_tolerance: float = 1e-3) -> None:
        """contact_tolerance: a sole this close to the ground (m) counts as in contact."""
        self.contact_tolerance = contact_tolerance
        self.t = 0.0
        self._q = np.zeros(model.NUM_JOINTS)
        self._dq = np.zeros(model.NUM_JOINTS)
        self._pelvis_pos = np.zeros(3)
        self._pelvis_rot = np.eye(3)
        self._support = 0  # index into model.SIDES

    def reset(self, left_sole: Pose2, right_sole: Pose2) -> Observation:
        """Stand with the soles at these world poses (x, y m, yaw rad), COM above their midpoint; t
        = 0."""
        sol = solve_whole_body(standing_target(tuple(left_sole), tuple(right_sole)))
        self._q = sol.q.copy()
        self._dq = np.zeros(model.NUM_JOINTS)
        self._pelvis_pos, self._pelvis_rot = sol.pelvis_pos, sol.pelvis_rot
        self._support = 0
        self.t = 0.0
        return self._observe()

    def step(self, joint_targets: np.ndarray, dt: float = JOINT_COMMAND_PERIOD_S) -> Observation:
        """Take the 12 joint targets (rad) as reached after ``dt`` s, the support sole fixed;
        observe."""
        q = np.array(joint_targets, dtype=float)
        if q.shape != (model.NUM_JOINTS,):
            raise ValueError(f"expected {model.NUM_JOINTS} joint targets, got {q.shape}")
        soles_now = self._soles_in_world(self._pelvis_pos, self._pelvis_rot, self._q)
        # Sole poses in the pelvis frame for the new angles.
        soles_in_pelvis = self._soles_in_world(_ORIGIN, _IDENTITY, q)
        support = self._support
        pos, rot = self._pelvis_holding(support, soles_now, soles_in_pelvis)
        other = 1 - support
        new_soles = self._soles_in_world(pos, rot, q)
        if new_soles[other][0][2] < new_soles[support][0][2] - 1e-9:
            # The swing sole would sink below the support: it is the one on the ground now.
            support = other
            pos, rot = self._pelvis_holding(support, soles_now, soles_in_pelvis)
        self._dq = (q - self._q) / dt
        self._q = q
        self._pelvis_pos, self._pelvis_rot = pos, rot
        self._support = support
        self.t += dt
        return self._observe()

    def close(self) -> None:
        """Nothing to release: the kinematic backend holds no simulator."""
        pass

    # --- internals --------------------------------------------------------------------------

    @staticmethod
    def _soles_in_world(
        pelvis_pos: np.ndarray, pelvis_rot: np.ndarray, q: np.ndarray
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        return [
            leg_fk(pelvis_pos, pelvis_rot, q[6 * k : 6 * k + 6], s)
            for k, s in enumerate(model.SIDES)
        ]

    @staticmethod
    def _pelvis_holding(
        support: int, soles_now: list, soles_in_pelvis: list
    ) -> tuple[np.ndarray, np.ndarray]:
        """Pelvis pose in world keeping the support sole's world pose unchanged."""
        sole_pos_w, sole_rot_w = soles_now[support]
        sole_pos_p, sole_rot_p = soles_in_pelvis[support]
        rot = sole_rot_w @ sole_rot_p.T
        return sole_pos_w - rot @ sole_pos_p, rot

    def _measure(self) -> Observation:
        pos, rot = self._pelvis_pos, self._pelvis_rot
        roll, pitch, yaw = rpy_of(rot)
        base = (float(pos[0]), float(pos[1]), float(pos[2]), roll, pitch, yaw)
        soles = self._soles_in_world(pos, rot, self._q)
        sole_obs = [(float(p[0]), float(p[1]), float(p[2]), yaw_of(r)) for p, r in soles]
        contacts = Contacts(*(p[2] <= self.contact_tolerance for p, _ in soles))
        cop = None
        com = com_in_world(pos, rot, self._q)
        if contacts.left and contacts.right:
            cop = (float(com[0]), float(com[1]))
        elif contacts.left or contacts.right:
            sole_pos, sole_rot = soles[0 if contacts.left else 1]
            local = sole_rot.T @ (com - sole_pos)
            lx = min(max(local[0], -model.FOOT_LENGTH / 2), model.FOOT_LENGTH / 2)
            ly = min(max(local[1], -model.FOOT_WIDTH / 2), model.FOOT_WIDTH / 2)
            point = sole_pos + sole_rot @ np.array([lx, ly, 0.0])
            cop = (float(point[0]), float(point[1]))
        # Any leg link frame other than the feet below the ground means a non-foot contact.
        non_foot = pos[2] <= 0.0
        for k, side in enumerate(model.SIDES):
            frames = leg_link_frames(pos, rot, self._q[6 * k : 6 * k + 6], side)
            non_foot = non_foot or any(p[2] <= 0.0 for p, _ in frames[:4])
        return Observation(
            t=self.t,
            base=base,
            left_sole=sole_obs[0],
            right_sole=sole_obs[1],
            contacts=contacts,
            cop=cop,
            q=_frozen(self._q),
            dq=_frozen(self._dq),
            fallen=is_fallen(base, non_foot),
        )
