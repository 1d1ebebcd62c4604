"""The exception hierarchy: every exception class railstep defines derives from RailstepError
(as schemas/errors.py promises), and the errors carry their data as attributes."""

import importlib
import inspect
import pkgutil

import pytest

import operator_cli
import robot_sim
import schemas
import services
from schemas.errors import RailstepError

PACKAGES = (schemas, robot_sim, services, operator_cli)


def railstep_modules() -> list[str]:
    """Every module of the railstep packages but the `__main__`s (importing one runs it)."""
    names = []
    for package in PACKAGES:
        for info in pkgutil.walk_packages(package.__path__, f"{package.__name__}."):
            if not info.name.endswith("__main__"):
                names.append(info.name)
    return names


def defined_exceptions() -> list[type[BaseException]]:
    found = []
    for name in railstep_modules():
        module = importlib.import_module(name)
        for _, value in inspect.getmembers(module, inspect.isclass):
            if (
                issubclass(value, BaseException)
                and value.__module__ == name
                and not value.__name__.startswith("_")
            ):
                found.append(value)
    return found


def test_every_public_exception_derives_from_railstep_error() -> None:
    exceptions = defined_exceptions()
    assert len(exceptions) >= 15  # the walk found the packages' errors, not nothing
    strays = [
        f"{e.__module__}.{e.__qualname__}" for e in exceptions if not issubclass(e, RailstepError)
    ]
    assert strays == []


def test_the_errors_carry_their_data() -> None:
    from operator_cli.scenario_io import ScenarioInputError, load_scenario
    from robot_sim.kinematics import UnreachableError, leg_ik
    from schemas import Target
    from services.api.auth import TokenError, check_token_policy
    from services.navigator.errors import TargetRejected
    from services.navigator.node import DeadMan, NavigatorNode
    from services.navigator.robot_params import robot_navigator_params

    with pytest.raises(ScenarioInputError) as scenario:
        load_scenario("/nonexistent/scenario.json")
    assert scenario.value.path == "/nonexistent/scenario.json"
    assert "cannot read" in scenario.value.problem

    with pytest.raises(TokenError) as token:
        check_token_policy("0.0.0.0", None, require_token=False)
    assert token.value.source == "RAILSTEP_API_TOKEN"

    node = NavigatorNode(robot_navigator_params(), 10.0, DeadMan(0.5))
    with pytest.raises(TargetRejected) as target:
        node.on_target(Target(t=0.0, x=20.0, y=0.0, theta=0.5, source="test"))
    assert (target.value.target, target.value.frame) == ((20.0, 0.0, 0.5), "world")
    with pytest.raises(TargetRejected, match="needs a robot state") as relative:
        node.on_target(Target(t=0.0, x=1.0, y=0.0, frame="robot", source="test"))
    assert relative.value.frame == "robot"

    import numpy as np

    with pytest.raises(UnreachableError) as unreachable:
        leg_ik(np.zeros(3), np.eye(3), np.array([0.0, 0.1, -5.0]), np.eye(3), "left")
    assert unreachable.value.side == "left" and unreachable.value.distance > 1.0
