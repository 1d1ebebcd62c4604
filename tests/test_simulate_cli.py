"""`railstep simulate` on the paper's Fig. 13: ends standing at the last target, and its MCAP
`railstep/robot/state` is enough to recompute the summary."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from planar import canonical_stance, midpoint
from schemas import JOINT_COMMAND_KEY, JOINT_STATE_KEY, MILESTONE_KEY, ROBOT_STATE_KEY
from schemas.scenario import Scenario
from services.common.mcap_log import read_recording
from services.navigator.paper import paper_scenario_text
from services.navigator.robot_params import robot_navigator_params
from services.navigator.scenario import planned_scenario
from services.simulation.summary import measured_stance


def simulate(tmp_path, scenario_text: str, *extra: str) -> subprocess.CompletedProcess:
    path = tmp_path / "scenario.json"
    path.write_text(scenario_text)
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "operator_cli.cli",
            "simulate",
            str(path),
            "--out",
            str(tmp_path / "run.mcap"),
            "--summary",
            str(tmp_path / "summary.json"),
            *extra,
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.fixture(scope="module")
def fig13_run(tmp_path_factory):
    tmp_path = tmp_path_factory.mktemp("fig13")
    result = simulate(tmp_path, paper_scenario_text("fig13_robot"))
    return tmp_path, result


def test_simulate_fig13_ends_standing_at_the_last_target(fig13_run):
    tmp_path, result = fig13_run
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["falls"] == 0 and summary["ticks_without_contact"] == 0
    assert summary["final_stance_error_mm"] <= 15 and summary["final_stance_error_deg"] <= 3
    assert summary["touchdown_error_step_mm"] <= 5 and summary["touchdown_error_step_deg"] <= 2
    assert "real time" in result.stdout and "falls 0" in result.stdout


def test_the_mcap_holds_every_topic_and_recomputes_the_summary(fig13_run):
    tmp_path, _ = fig13_run
    recording = read_recording(tmp_path / "run.mcap")
    by_key: dict[str, list] = {}
    for item in recording:
        by_key.setdefault(item.key, []).append(item.message)
    assert {MILESTONE_KEY, ROBOT_STATE_KEY, JOINT_COMMAND_KEY, JOINT_STATE_KEY} <= set(by_key)
    states = by_key[ROBOT_STATE_KEY]
    duration = states[-1].t - states[0].t
    assert len(states) / duration >= 100.0  # >= 100 Hz of measured state
    milestones = by_key[MILESTONE_KEY]
    assert [m.i for m in milestones] == sorted(m.i for m in milestones)
    assert {"i", "swing", "left", "right", "com", "target"} <= set(type(milestones[0]).model_fields)

    summary = json.loads((tmp_path / "summary.json").read_text())
    scenario = planned_scenario(
        Scenario.model_validate_json(paper_scenario_text("fig13_robot")), robot_navigator_params()
    )
    final = measured_stance(states[-1])
    com = midpoint(final.left, final.right)
    target = scenario.targets[-1]
    goal = canonical_stance(target, scenario.params.p_fc, scenario.params.theta_fb)
    assert summary["min_base_height_m"] == pytest.approx(min(s.base[2] for s in states))
    assert summary["final_com_error_mm"] == pytest.approx(
        1e3 * math.hypot(com.x - target.x, com.y - target.y)
    )
    assert summary["final_stance_error_mm"] == pytest.approx(
        1e3
        * max(
            math.hypot(final.left.x - goal.left.x, final.left.y - goal.left.y),
            math.hypot(final.right.x - goal.right.x, final.right.y - goal.right.y),
        )
    )
    assert summary["falls"] == int(any(s.fallen for s in states))


def test_the_recorded_milestones_are_the_steps_walked(fig13_run):
    """A milestone with a swing foot is a step the summary counts, each once; the navigator's
    millimetre 'steps' at the goal (measured feet are never exactly on it) are recorded as
    the standing answers the walk takes them for, swing null and the feet where they are."""
    tmp_path, _ = fig13_run
    milestones = [item.message for item in read_recording(tmp_path / "run.mcap")
                  if item.key == MILESTONE_KEY]  # fmt: skip
    summary = json.loads((tmp_path / "summary.json").read_text())
    stepping = [m.i for m in milestones if m.swing is not None]
    assert len(stepping) == len(set(stepping)) == summary["steps"]
    standing = [m for m in milestones if m.swing is None]
    assert standing, "the run ends standing at its last target"
    last_step = max(stepping)
    assert all(m.i == last_step + 1 for m in standing)


def test_simulate_refuses_a_malformed_scenario_with_exit_2(tmp_path):
    result = simulate(tmp_path, '{"params": {}, "initial": {}, "targets": [], "steps": 1}')
    assert result.returncode == 2
    assert "Traceback" not in result.stderr and "initial" in result.stderr
