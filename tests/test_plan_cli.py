"""`railstep plan`: the JSON contract and every malformed input, through the real command."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from services.navigator.paper import paper_scenario, paper_scenario_text
from services.navigator.planner import METHODS, plan
from services.navigator.serialize import plan_document

STEP_KEYS = {"i", "swing", "left", "right", "com", "target", "s", "feasible", "escape"}


def railstep_plan(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "operator_cli.cli", "plan", *args],
        input=stdin,
        capture_output=True,
        text=True,
        timeout=60,
    )


@pytest.mark.parametrize("method", METHODS)
def test_plan_prints_one_document_with_exactly_the_requested_steps(method, tmp_path):
    path = tmp_path / "fig11.json"
    path.write_text(paper_scenario_text("fig11"))
    result = railstep_plan(str(path), "--method", method)
    assert result.returncode == 0, result.stderr
    document = json.loads(result.stdout)
    assert document["method"] == method
    scenario = paper_scenario("fig11")
    assert [s["i"] for s in document["steps"]] == list(range(1, scenario.steps + 1))
    for step in document["steps"]:
        assert set(step) == STEP_KEYS
        assert step["swing"] in ("left", "right", None)
    expected = plan_document(
        method, plan(scenario.params, scenario.initial, scenario.targets, scenario.steps, method)
    )
    assert document == json.loads(json.dumps(expected))


def test_standing_steps_repeat_the_poses_with_no_swing():
    result = railstep_plan("-", stdin=paper_scenario_text("fig11"))
    steps = json.loads(result.stdout)["steps"]
    assert [s["swing"] for s in steps[4:]] == [None, None]
    assert steps[4]["left"] == steps[3]["left"] and steps[5]["right"] == steps[3]["right"]
    assert steps[4]["com"] == pytest.approx([0.21, -0.07, 0.0], abs=1e-12)


def valid() -> dict:
    return json.loads(paper_scenario_text("fig11"))


def broken(mutate) -> str:
    document = valid()
    mutate(document)
    return json.dumps(document)


MALFORMED = {
    "missing params": (lambda d: d.pop("params"), "params"),
    "missing initial": (lambda d: d.pop("initial"), "initial"),
    "missing p_fc": (lambda d: d["params"].pop("p_fc"), "params.p_fc"),
    "string number": (lambda d: d["params"]["p_fc"].__setitem__(1, "0.05"), "params.p_fc.1"),
    "bool number": (lambda d: d["targets"][0].__setitem__(0, True), "targets.0.0"),
    "short pose": (lambda d: d["initial"].__setitem__("left", [0.0, 0.05]), "initial.left"),
    "unknown field": (lambda d: d.__setitem__("speed", 2), "speed"),
    "no targets": (lambda d: d.__setitem__("targets", []), "targets"),
    "zero steps": (lambda d: d.__setitem__("steps", 0), "steps"),
    "float steps": (lambda d: d.__setitem__("steps", 2.5), "steps"),
    "empty area": (
        lambda d: d["params"]["landing_area"].__setitem__("x", [0.1, -0.06]),
        "landing_area.x",
    ),
    "negative foot": (
        lambda d: d["params"]["foot"].__setitem__("width", -0.01),
        "params.foot.width",
    ),
    "initial stance outside the area": (
        lambda d: d["initial"].__setitem__("left", [0.0, 0.40, 0.0]),
        "initial stance",
    ),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_a_malformed_scenario_exits_2_with_one_line_naming_the_field(case):
    mutate, field = MALFORMED[case]
    result = railstep_plan("-", stdin=broken(mutate))
    assert_clean_error(result, field)


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity", "1e400"])
def test_non_finite_numbers_are_refused(literal):
    text = paper_scenario_text("fig11").replace('"theta_fb": 0.0', f'"theta_fb": {literal}')
    assert_clean_error(railstep_plan("-", stdin=text), "params.theta_fb")


# Issue 17's two scenarios, verbatim: areas that break the method's precondition. They used to
# start and then fail part way (or walk 3,000 steps without arriving); now refused at load.
CANONICAL_YAW_OUTSIDE = '{"params":{"p_fc":[0,0.05],"landing_area":{"x":[-0.06,0.10],"y":[0.07,0.16],"theta":[0.1,0.5]},"foot":{"length":0.10,"width":0.065}},"initial":{"left":[0,0.05,0.3],"right":[0,-0.05,0]},"targets":[[0.3,0,0]],"steps":60}'  # noqa: E501
SOLES_TOUCH = '{"params":{"p_fc":[0,0.05],"landing_area":{"x":[-0.06,0.10],"y":[0.07,0.16],"theta":[-0.35,0.70]},"foot":{"length":0.10,"width":0.10}},"initial":{"left":[0,0.05,0],"right":[0,-0.05,0]},"targets":[[0,0,1.0]],"steps":40}'  # noqa: E501


@pytest.mark.parametrize(
    ("text", "field"),
    [(CANONICAL_YAW_OUTSIDE, "params.landing_area.theta"), (SOLES_TOUCH, "params.foot")],
    ids=["canonical yaw outside the area", "soles touch in the canonical stance"],
)
def test_an_area_that_misses_the_canonical_stance_is_refused_at_load(text, field):
    assert_clean_error(railstep_plan("-", stdin=text), field)


def test_a_stance_the_navigator_produced_mid_walk_starts_a_plan():
    document = valid()
    document["initial"] = {"left": [0.0, 0.05, 0.0], "right": [0.07, -0.08, 0.0]}  # fig11, i=1
    document["targets"] = document["targets"][1:]
    result = railstep_plan("-", stdin=json.dumps(document))
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["steps"][-1]["left"] == pytest.approx([0.21, -0.02, 0.0])


@pytest.mark.parametrize(
    ("x", "method"),
    [("1e155", "self-consistent"), ("1e308", "neo"), ("1e308", "nishiwaki"), ("-2e9", "neo")],
)
def test_coordinates_beyond_the_limit_are_refused_as_input(x, method):
    """They crashed with an OverflowError traceback (1e155; 1e308 the baselines too)."""
    document = valid()
    document["targets"] = [[0.0, 0.0, 0.0]]
    text = json.dumps(document).replace("[[0.0, 0.0, 0.0]]", f"[[{x}, 0.0, 0.0]]")
    result = railstep_plan("-", "--method", method, stdin=text)
    assert_clean_error(result, "targets.0.0")
    assert "1000000000" in result.stderr


def test_unreadable_and_non_json_files_are_refused(tmp_path):
    assert_clean_error(railstep_plan(str(tmp_path / "absent.json")), "cannot read")
    garbage = tmp_path / "garbage.json"
    garbage.write_text("{not json")
    assert_clean_error(railstep_plan(str(garbage)), "JSON")


def assert_clean_error(result: subprocess.CompletedProcess, needle: str) -> None:
    assert result.returncode == 2, (result.stdout, result.stderr)
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stderr
    assert needle in lines[0], lines[0]
