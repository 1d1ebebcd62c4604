"""The navigator as the service and the CLI use it: streaming decisions and whole plans."""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial
from typing import Literal

from planar import Pose2, Stance
from services.navigator.baselines import neo_step, nishiwaki_step
from services.navigator.errors import DeadlockError, TargetRejected
from services.navigator.milestone import Milestone
from services.navigator.overlap import FootOverlap
from services.navigator.params import NavigatorParams
from services.navigator.self_consistent import ARRIVAL_TOL, self_consistent_step
from services.navigator.stance_check import (
    STANCE_LIMIT,
    check_canonical_stance,
    check_initial_stance,
    check_pose_values,
    check_stance_values,
)

Method = Literal["self-consistent", "neo", "nishiwaki"]
METHODS: tuple[Method, ...] = ("self-consistent", "neo", "nishiwaki")


class Navigator:
    """Streaming navigator: the latest target may change at any time; each call to
    `next_milestone` decides one step from the feet it is given (measured or planned).

    Poses in the world frame (m, rad). The parameters must satisfy the method's precondition
    (`check_canonical_stance`: ConfigError otherwise).
    """

    def __init__(
        self,
        params: NavigatorParams,
        method: Method = "self-consistent",
        arrival_tol: float = ARRIVAL_TOL,
    ) -> None:
        if method not in METHODS:
            raise ValueError(f"unknown method {method!r}, expected one of {', '.join(METHODS)}")
        self._overlap = FootOverlap(params.foot) if params.foot is not None else None
        check_canonical_stance(params, self._overlap)
        self.params = params
        self.method = method
        self.arrival_tol = arrival_tol
        self._target: Pose2 | None = None
        self._last_swing: str | None = None

    @property
    def overlap(self) -> FootOverlap | None:
        """The sole-overlap test of these parameters (None without a foot shape)."""
        return self._overlap

    @property
    def target(self) -> Pose2 | None:
        """The world goal (m, rad) it steers to, None before the first."""
        return self._target

    def set_target(self, target: Pose2) -> None:
        """The target COM configuration (world frame, m, rad); TargetRejected (a ValueError) if
        a coordinate is not finite or beyond COORDINATE_LIMIT."""
        pose = Pose2(*map(float, target))
        try:
            check_pose_values(pose, "target")
        except ValueError as error:
            raise TargetRejected(str(error), tuple(pose), "world") from None
        self._target = pose.wrapped()

    def next_milestone(self, stance: Stance, keep_swing: str | None = None) -> Milestone:
        """The next step from `stance`. keep_swing: replanning a step already announced with
        this foot, keep it if that foot can still advance (the other may then be refused)."""
        check_stance_values(stance, STANCE_LIMIT)
        if self._target is None:
            raise ValueError("no target set: call set_target first")
        if self.method == "self-consistent":
            milestone = self._self_consistent(stance, keep_swing)
        else:
            step = neo_step if self.method == "neo" else nishiwaki_step
            milestone = step(
                self.params, stance, self._target, self._baseline_swing(stance), self._overlap
            )
        if milestone.swing is not None:
            self._last_swing = milestone.swing
        return milestone

    def _self_consistent(self, stance: Stance, keep_swing: str | None) -> Milestone:
        step = partial(self_consistent_step, self.params, stance, self._target, self._overlap,
                       arrival_tol=self.arrival_tol)  # fmt: skip
        if keep_swing is not None:
            try:
                kept = step(sides=(keep_swing,))
            except DeadlockError:  # that foot alone cannot escape: the other one may
                kept = None
            if kept is not None and kept.swing == keep_swing:
                return kept
        return step()

    def _baseline_swing(self, stance: Stance) -> str:
        """Feet alternate, the first one chosen as the self-consistent method would."""
        if self._last_swing is not None:
            return "right" if self._last_swing == "left" else "left"
        first = self_consistent_step(self.params, stance, self._target, self._overlap)
        return first.swing or "left"


def plan(
    params: NavigatorParams,
    initial: Stance,
    targets: Sequence[Pose2],
    steps: int,
    method: Method = "self-consistent",
) -> list[tuple[int, Milestone]]:
    """Steps i = 1..steps; targets[k] is the target at step k+1, the last one then held.

    The initial stance must be one some step could have produced (`check_initial_stance`).
    """
    if not targets:
        raise ValueError("targets: at least one target is needed")
    navigator = Navigator(params, method)
    check_initial_stance(params, initial, navigator.overlap)
    stance, result = initial, []
    for i in range(1, steps + 1):
        navigator.set_target(targets[min(i, len(targets)) - 1])
        milestone = navigator.next_milestone(stance)
        result.append((i, milestone))
        stance = milestone.stance
    return result
