"""The walking loop on the exact kinematic backend: fast checks of the loop's bookkeeping."""

from __future__ import annotations

import pytest

from planar import Pose2, compose
from services.pattern_generator.footstep import Footstep
from services.simulation import plans
from services.simulation.walk import (
    StepRequest,
    footstep_source,
    measured_stance,
    walk,
)

kinematic_backend = pytest.importorskip("robot_sim.kinematic_backend")
START = plans.canonical(Pose2(0.0, 0.0, 0.0))


def test_the_source_is_asked_at_each_step_start_with_the_measured_feet() -> None:
    steps = plans.straight(START, 6, 0.05)
    requests: list[StepRequest] = []
    inner = footstep_source(steps)

    def source(req: StepRequest) -> Footstep | None:
        requests.append(req)
        return inner(req)

    result = walk(kinematic_backend.KinematicBackend(), source, start=START)
    assert not result.fallen and result.ik_failures == 0
    assert result.footsteps == steps
    starts = [r.sample.tick for r in result.records if r.sample.step_started]
    # One request while standing, then one per step start; the last ones return None.
    assert [q.step_index for q in requests[: len(steps)]] == list(range(len(steps)))
    assert len(starts) == len(steps)
    for q in requests[1 : len(steps)]:
        # The request's base is the stance after the step in progress, whose support foot is
        # the measured one.
        assert q.base != q.measured
    assert len(result.touchdowns) == len(steps)
    for td in result.touchdowns:
        assert td.position_error < 1e-4 and abs(td.error[2]) < 1e-4
    final = measured_stance(result.final)
    for side in ("left", "right"):
        assert tuple(final.foot(side)) == pytest.approx(tuple(steps[-1].foot(side)), abs=1e-4)
    assert all(r.obs.contacts.left or r.obs.contacts.right for r in result.records)


def test_a_milestone_from_the_inbox_replaces_the_next_step_only() -> None:
    steps = plans.straight(START, 4, 0.05)
    detour = Footstep("right", steps[1].left, compose(steps[1].left, (0.0, -0.1, 0.2)))
    sent = {"done": False}
    state = {"ticks": 0}

    def inbox() -> Footstep | None:
        state["ticks"] += 1
        # Mid-swing of step 0 (ticks 120..200): replaces step 1, the next not started.
        if not sent["done"] and state["ticks"] == 160:
            sent["done"] = True
            return detour
        return None

    result = walk(kinematic_backend.KinematicBackend(), footstep_source(steps[:2]), start=START,
                  inbox=inbox)  # fmt: skip
    assert sent["done"] and not result.fallen
    assert result.footsteps == [steps[0], detour]
    final = measured_stance(result.final)
    assert tuple(final.right) == pytest.approx(tuple(detour.right), abs=1e-4)
    assert tuple(final.left) == pytest.approx(tuple(steps[0].left), abs=1e-4)


def test_negligible_milestones_count_as_standing_and_the_walk_ends() -> None:
    tiny = Footstep("left", compose(START.left, (0.001, 0.0, 0.0)), START.right)

    def source(_: StepRequest) -> Footstep:
        return tiny  # a navigator that never sees its goal exactly

    result = walk(kinematic_backend.KinematicBackend(), source, start=START, max_time=10.0,
                  keep_records=False)  # fmt: skip
    assert result.footsteps == []
    assert len(result.records) == 1
    assert result.sim_time < 2.0


def test_a_walk_figure_is_written(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from services.simulation.plot import plot_walk

    steps = plans.straight(START, 2, 0.05)
    result = walk(kinematic_backend.KinematicBackend(), footstep_source(steps), start=START)
    out = plot_walk(result, tmp_path / "walk.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
