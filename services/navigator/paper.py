"""The paper's Section IV scenarios, shipped as scenario files beside this module."""

from __future__ import annotations

from dataclasses import replace
from importlib import resources

from schemas.scenario import Scenario
from services.navigator.scenario import PlannedScenario, planned_scenario

# fig13_robot: Fig. 13's targets with the robot's own parameters (`railstep simulate`).
PAPER_SCENARIOS = ("fig9_upper", "fig9_lower", "fig11", "fig13", "fig13_robot")


def paper_scenario_text(name: str) -> str:
    """The JSON text of paper scenario ``name`` (one of ``PAPER_SCENARIOS``, else ValueError)."""
    if name not in PAPER_SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}, expected one of {', '.join(PAPER_SCENARIOS)}")
    return resources.files("services.navigator").joinpath(f"scenarios/{name}.json").read_text()


def paper_scenario(name: str, *, unbounded: bool = False) -> PlannedScenario:
    """A paper scenario; `unbounded` drops its landing area and overlap test (Sec. II.B)."""
    planned = planned_scenario(Scenario.model_validate_json(paper_scenario_text(name)))
    if unbounded:
        planned = replace(planned, params=replace(planned.params, landing_area=None, foot=None))
    return planned
