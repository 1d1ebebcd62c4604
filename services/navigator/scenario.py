"""From the scenario file's validated models to the navigator's own types."""

from __future__ import annotations

from dataclasses import dataclass

from planar import Pose2, Stance
from schemas.scenario import Scenario, ScenarioParams
from services.navigator.errors import ConfigError
from services.navigator.params import FootShape, LandingArea, NavigatorParams
from services.navigator.stance_check import check_canonical_stance


@dataclass(frozen=True)
class PlannedScenario:
    """A scenario in the navigator's types: world-frame poses (m, rad), steps to plan."""

    params: NavigatorParams
    initial: Stance
    targets: tuple[Pose2, ...]
    steps: int


def navigator_params(
    spec: ScenarioParams, defaults: NavigatorParams | None = None
) -> NavigatorParams:
    """Navigator parameters from a scenario; a missing p_fc / area / foot takes the default's.

    ConfigError, its message starting with the scenario field (`params.landing_area.theta: ...`),
    when they cannot define a navigator, the canonical-stance precondition included.
    """
    try:
        params = _navigator_params(spec, defaults)
        check_canonical_stance(params)
    except ConfigError as error:
        raise ConfigError(f"params.{error}") from None
    return params


def _navigator_params(spec: ScenarioParams, defaults: NavigatorParams | None) -> NavigatorParams:
    p_fc = spec.p_fc if spec.p_fc is not None else (defaults.p_fc if defaults else None)
    if p_fc is None:
        raise ConfigError("p_fc: required (offset from the COM to the left foot, m)")
    if spec.landing_area is not None:
        area: LandingArea | None = LandingArea(
            spec.landing_area.x, spec.landing_area.y, spec.landing_area.theta
        )
    else:
        area = defaults.landing_area if defaults else None
    if spec.foot is not None:
        foot: FootShape | None = FootShape(spec.foot.length, spec.foot.width)
    else:
        foot = defaults.foot if defaults else None
    return NavigatorParams(p_fc=tuple(p_fc), theta_fb=spec.theta_fb, landing_area=area, foot=foot)


def planned_scenario(
    scenario: Scenario, defaults: NavigatorParams | None = None
) -> PlannedScenario:
    """The scenario's parameters (checked as in `navigator_params`), stance and targets."""
    params = navigator_params(scenario.params, defaults)
    initial = Stance(
        Pose2(*scenario.initial.left).wrapped(), Pose2(*scenario.initial.right).wrapped()
    )
    targets = tuple(Pose2(*t).wrapped() for t in scenario.targets)
    return PlannedScenario(params, initial, targets, scenario.steps)
