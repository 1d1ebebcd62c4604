"""The one small interface every robot backend implements, and its measured observation.

Shape taken from upkie's backends: `reset`, `step`, `observation`, `close`. Units SI; world frame
z up with the ground at z = 0; joint arrays in `model.JOINT_NAMES` order. The implementations
import this module and never the reverse; `robot_sim.registry` builds them by name.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np

from planar import Pose2
from schemas.rates import JOINT_COMMAND_PERIOD_S

#: A pelvis below this height (m, world z of the pelvis origin) counts as fallen.
FALL_BASE_HEIGHT = 0.13
#: A pelvis tilted more than this (rad, angle between its z axis and world z) counts as fallen.
FALL_TILT = 0.7


class Contacts(NamedTuple):
    """Which sole touches the ground."""

    left: bool
    right: bool


@dataclass(frozen=True)
class Observation:
    """What a backend measured at simulated time `t` (s).

    base: pelvis x, y, z (m), roll, pitch, yaw (rad; R = Rz(yaw) Ry(pitch) Rx(roll)) in world.
    left_sole / right_sole: sole frame x, y, z (m), yaw (rad) in world.
    contacts: which foot touches the ground. cop: centre of pressure (x, y) in world (m), None
    when airborne. q, dq: 12 joint angles (rad) and rates (rad/s). fallen: pelvis too low or too
    tilted, or a link other than a foot touching the ground.
    """

    t: float
    base: tuple[float, float, float, float, float, float]
    left_sole: tuple[float, float, float, float]
    right_sole: tuple[float, float, float, float]
    contacts: Contacts
    cop: tuple[float, float] | None
    q: np.ndarray
    dq: np.ndarray
    fallen: bool


@runtime_checkable
class RobotBackend(Protocol):
    """A simulated robot: reset standing, stepped with joint position targets, observed (world
    frame, SI units). Built by name with `robot_sim.registry.make_backend`."""

    def reset(self, left_sole: Pose2, right_sole: Pose2) -> Observation:
        """Put the robot standing, settled, with its soles at these poses; t restarts at 0."""
        ...

    def step(self, joint_targets: np.ndarray, dt: float = JOINT_COMMAND_PERIOD_S) -> Observation:
        """Hold these 12 joint position targets (rad) for dt (s) and observe."""
        ...

    def observation(self) -> Observation:
        """The latest observation (no simulation)."""
        ...

    def close(self) -> None:
        """Release the simulator (idempotent)."""
        ...


class MeasuringBackend(ABC):
    """What both backends share: the latest Observation, measured on demand.

    A subclass implements `_measure() -> Observation` (no simulation step) and calls `_observe()`
    after each reset and step; `observation()` then answers without measuring again.
    """

    _obs: Observation | None = None

    @abstractmethod
    def _measure(self) -> Observation:
        """The robot as it is now (no simulation step)."""

    def _observe(self) -> Observation:
        """Measure now and keep it as the latest observation."""
        self._obs = self._measure()
        return self._obs

    def observation(self) -> Observation:
        """The latest observation (measured now if none yet; no simulation step)."""
        return self._obs if self._obs is not None else self._observe()


def tilt_of(roll: float, pitch: float) -> float:
    """Angle (rad) between the body z axis and world z for the given roll and pitch."""
    return math.acos(max(-1.0, min(1.0, math.cos(roll) * math.cos(pitch))))


def is_fallen(base: tuple[float, ...], non_foot_contact: bool) -> bool:
    """Whether a robot with pelvis pose `base` (x, y, z m, roll, pitch, yaw rad, world) has
    fallen: pelvis below FALL_BASE_HEIGHT, tilted past FALL_TILT, or a non-foot link on the
    ground (`non_foot_contact`)."""
    return base[2] < FALL_BASE_HEIGHT or tilt_of(base[3], base[4]) > FALL_TILT or non_foot_contact


def _frozen(a: Any) -> np.ndarray:
    arr = np.array(a, dtype=float)
    arr.flags.writeable = False
    return arr
