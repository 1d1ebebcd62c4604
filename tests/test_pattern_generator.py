"""The online pattern generator: ZMP in the support polygon, online milestones, standing,
re-anchoring to the measured support foot."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planar import Pose2, Stance, compose, mean_yaw
from planar import relative_pose as relative
from services.pattern_generator.footstep import Footstep, footstep_from_milestone
from services.pattern_generator.generator import PatternConfig, PatternGenerator, PatternSample
from services.simulation import plans

FOOT_LENGTH, FOOT_WIDTH = 0.100, 0.065
START = plans.canonical(Pose2(0.0, 0.0, 0.0))


def run(
    steps: list[Footstep], start: Stance = START, ticks: int | None = None,
    config: PatternConfig | None = None,
) -> tuple[PatternGenerator, list[PatternSample]]:  # fmt: skip
    """Steps handed out one at a time, at each step start, as the walking loop does."""
    pg = PatternGenerator(start, config)
    it = iter(steps)
    n = ticks if ticks is not None else (len(steps) + 4) * pg.config.n_step
    out = []
    for _ in range(n):
        s = pg.tick()
        if s.wants_milestone:
            pg.submit(next(it, None))
        out.append(s)
    return pg, out


def margin(point: tuple[float, float], sole: tuple[float, float, float, float]) -> float:
    """Distance (m) from a point to the edge of the sole rectangle, negative outside."""
    local = relative((point[0], point[1], 0.0), (sole[0], sole[1], sole[3]))
    return min(FOOT_LENGTH / 2 - abs(local.x), FOOT_WIDTH / 2 - abs(local.y))


def single_support_margins(samples: list[PatternSample]) -> tuple[float, float]:
    """Smallest margins of the reference ZMP and of the planned (cart-table) ZMP in single
    support. The planned ZMP of sample k is that of the state after the tick, i.e. of k+1."""
    ref_m, plan_m = math.inf, math.inf
    for s, nxt in zip(samples, samples[1:], strict=False):
        if s.phase != "single" or nxt.phase != "single":
            continue
        sole = s.left_sole if s.support == "left" else s.right_sole
        ref_m = min(ref_m, margin(nxt.zmp_ref, sole))
        plan_m = min(plan_m, margin(s.zmp, sole))
    return ref_m, plan_m


SCENARIOS = {
    "straight": plans.straight(START, 20, 0.05),
    "backwards": plans.straight(START, 10, -0.04),
    "sideways_left": plans.sideways(START, 4, 0.03),
    "sideways_right": plans.sideways(START, 4, -0.03),
    "turn_180": plans.turn_in_place(START, math.pi, 0.3),
    "pivot": plans.pivot_turn(START, math.pi / 2, 3, "left"),
}


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_zmp_stays_in_the_support_foot_with_margin(name: str) -> None:
    _, samples = run(SCENARIOS[name])
    ref_m, plan_m = single_support_margins(samples)
    assert ref_m >= 0.015
    assert plan_m >= 0.015


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_every_step_lands_on_its_footstep_and_the_robot_stands(name: str) -> None:
    steps = SCENARIOS[name]
    pg, samples = run(steps)
    assert pg.steps_started == len(steps)
    last = samples[-1]
    assert last.phase == "stand" and pg.standing
    target = steps[-1]
    assert last.left_sole == pytest.approx((*target.left[:2], 0.0, target.left[2]), abs=1e-12)
    assert last.right_sole == pytest.approx((*target.right[:2], 0.0, target.right[2]), abs=1e-12)
    mid = 0.5 * (np.array(target.left[:2]) + np.array(target.right[:2]))
    assert last.com[:2] == pytest.approx(tuple(mid), abs=1e-4)
    assert np.hypot(*last.com_vel) < 1e-3
    for s in samples:  # angles wrapped
        for a in (s.pelvis_yaw, s.left_sole[3], s.right_sole[3]):
            assert -math.pi < a <= math.pi


def test_touchdowns_and_liftoffs_follow_the_step_timing() -> None:
    pg, samples = run(SCENARIOS["straight"][:4])
    cfg = pg.config
    starts = [s.tick for s in samples if s.step_started]
    lifts = [s.tick for s in samples if s.liftoff]
    downs = [s.tick for s in samples if s.touchdown]
    assert np.all(np.diff(starts) == cfg.n_step)
    assert [t - s for s, t in zip(starts, lifts, strict=True)] == [cfg.n_ds] * 4
    assert [t - s for s, t in zip(starts, downs, strict=True)] == [cfg.n_step] * 4
    # Exactly one foot off the ground in single support, none in double support.
    for s in samples:
        airborne = sum(z > 1e-9 for z in (s.left_sole[2], s.right_sole[2]))
        assert airborne <= 1
        if s.phase != "single":
            assert airborne == 0


def test_a_milestone_arriving_mid_swing_never_alters_the_current_swing() -> None:
    steps = SCENARIOS["straight"]
    other = Footstep("right", steps[2].left, Pose2(0.30, -0.06, -0.2))  # a different step 3
    ref_pg, ref = run(steps, ticks=700)
    pg = PatternGenerator(START)
    it = iter(steps)
    out = []
    changed_at = None
    for _ in range(700):
        s = pg.tick()
        if s.wants_milestone:
            pg.submit(next(it, None))
        if changed_at is None and s.phase == "single" and s.step_index == 2 and s.tick % 7 == 0:
            assert pg.submit(other) == "taken"  # mid-swing of step 2: replaces step 3
            changed_at = s.tick
        out.append(s)
    assert changed_at is not None
    swing_side = steps[2].swing
    end = next(s.tick for s in ref if s.touchdown and s.tick > changed_at)
    for a, b in zip(ref[changed_at:end], out[changed_at:end], strict=True):
        assert getattr(a, f"{swing_side}_sole") == getattr(b, f"{swing_side}_sole")
    # ... and the step after it is the new one.
    landed_3 = next(s for s in out if s.touchdown and s.tick > end)
    assert landed_3.right_sole == pytest.approx((0.30, -0.06, 0.0, -0.2), abs=1e-12)


def _walk_to(pg: PatternGenerator, steps: list[Footstep], tick: int) -> None:
    it = iter(steps)
    while pg.tick_count < tick:
        if pg.tick().wants_milestone:
            pg.submit(next(it, None))


def test_changes_to_the_next_step_follow_the_lock_rules() -> None:
    steps = SCENARIOS["straight"]  # step 0 (left swing) runs ticks 101-200, step 1 swings right
    moved = replace(steps[1], right=compose(steps[1].right, (0.01, 0.0, 0.0)))
    swapped = Footstep("left", compose(steps[0].left, (0.03, 0.0, 0.0)), steps[0].right)

    def at(tick: int) -> PatternGenerator:
        pg = PatternGenerator(START)
        _walk_to(pg, steps, tick)
        assert pg.active is not None and pg.active.index == 0 and len(pg.pending) == 1
        return pg

    pg = at(101 + 5)  # 0.45 s left in step 0
    assert pg.submit(swapped) == "refused"  # never swap the support foot of the queued step
    assert pg.pending == [steps[1]]
    assert pg.submit(None) == "taken" and pg.pending == []  # an early stop
    pg = at(101 + 30)  # 0.35 s left
    assert pg.submit(moved) == "taken"  # same support foot, new landing
    assert pg.submit(None) == "refused"  # too late to stop: the queued step stays
    assert pg.pending == [moved]
    # A stop was planned and a step comes late: the robot stops, stands, then steps.
    pg = at(101 + 5)
    assert pg.submit(None) == "taken"
    for _ in range(30):
        pg.tick()
    assert pg.submit(moved) == "deferred"
    samples = [pg.tick() for _ in range(400)]
    start = next(s for s in samples if s.step_started)
    assert start.tick == 201 + pg.config.ticks(pg.config.start_delay)
    assert all(s.phase == "stand" for s in samples if 201 <= s.tick < start.tick)
    ref_m, plan_m = single_support_margins(samples)
    assert min(ref_m, plan_m) >= 0.015


def test_a_late_support_change_while_standing_is_refused() -> None:
    steps = SCENARIOS["straight"]
    flipped = Footstep("right", START.left, compose(START.right, (0.03, 0.0, 0.0)))
    pg = PatternGenerator(START)
    pg.submit(steps[0])  # left swing, starts at tick 100
    for _ in range(80):
        pg.tick()
    assert pg.submit(flipped) == "refused"
    assert pg.submit(None) == "refused"
    assert pg.pending == [steps[0]] and pg.next_start == 100
    pg2 = PatternGenerator(START)
    pg2.submit(steps[0])
    for _ in range(5):  # 0.475 s before the start, more than lock_time
        pg2.tick()
    assert pg2.submit(flipped) == "taken"
    assert pg2.next_start == 100


def test_without_milestones_the_robot_finishes_its_step_and_stands() -> None:
    steps = SCENARIOS["straight"][:3]  # ends with the right foot ahead: no closing step
    pg, samples = run(steps, ticks=(3 + 6) * 100)
    last = samples[-1]
    assert last.phase == "stand" and last.left_sole[2] == 0.0 and last.right_sole[2] == 0.0
    mid = 0.5 * (np.array(last.left_sole[:2]) + np.array(last.right_sole[:2]))
    assert last.com[:2] == pytest.approx(tuple(mid), abs=1e-4)
    assert last.zmp_ref == pytest.approx(tuple(mid), abs=1e-12)
    # Still asking for milestones while standing, once per step period.
    asks = [s.tick for s in samples[-300:] if s.wants_milestone]
    assert len(asks) == 3


def test_preview_beyond_the_known_steps_is_padded_with_standing() -> None:
    pg = PatternGenerator(START)
    step = SCENARIOS["straight"][0]
    pg.submit(step)
    window = pg._ref.window(0, pg.gains.horizon)
    mid = 0.5 * (np.array(step.left[:2]) + np.array(step.right[:2]))
    assert window[-1] == pytest.approx(tuple(mid))
    support = step.right[:2]
    assert any(np.allclose(w, support) for w in window)


def test_the_first_step_waits_for_the_preview_and_the_com_shifts_first() -> None:
    pg, samples = run(SCENARIOS["sideways_left"][:1], ticks=300)
    start = next(s for s in samples if s.step_started)
    assert start.tick * pg.config.dt >= pg.config.start_delay - 1e-9
    # The COM moved toward the support (right) foot before the swing.
    lift = next(s for s in samples if s.liftoff)
    assert lift.com[1] < -0.01


def test_reanchoring_moves_the_plan_onto_the_measured_support_foot() -> None:
    steps = SCENARIOS["straight"][:4]
    pg = PatternGenerator(START)
    it = iter(steps)
    offset = Pose2(0.004, -0.003, 0.03)  # the support foot of step 0 slipped by this
    checked = False
    prev: PatternSample | None = None
    for _ in range(900):
        a = pg.active
        measured = None
        if a is not None and a.index == 0 and pg.tick_count == a.start + pg.config.n_step:
            feet = dict(pg.feet)  # touchdown of step 0, measured: the support has slipped
            feet[a.swing_side] = a.landing
            feet[a.support_side] = compose(feet[a.support_side], offset)
            measured = Stance(feet["left"], feet["right"])
        s = pg.tick(measured)
        if s.wants_milestone:
            pg.submit(next(it, None))
        if measured is not None:
            assert s.touchdown and s.step_started and s.support == a.swing_side
            assert s.anchor_correction is not None
            assert s.anchor_correction[2] == pytest.approx(offset.theta)
            side = a.support_side  # the anchor: the foot that carried the swing
            sup = getattr(s, f"{side}_sole")
            m = measured.foot(side)
            assert sup == pytest.approx((m.x, m.y, 0.0, m.theta))
            land = getattr(s, f"{a.swing_side}_sole")
            assert land == pytest.approx((*a.landing[:2], 0.0, a.landing[2]))
            # The COM seen from the support foot did not jump (joints see no discontinuity).
            assert prev is not None
            psup = getattr(prev, f"{side}_sole")
            before = relative((*prev.com[:2], 0.0), (psup[0], psup[1], psup[3]))
            after = relative((*s.com[:2], 0.0), (sup[0], sup[1], sup[3]))
            assert math.hypot(after.x - before.x, after.y - before.y) < 1.5e-3
            # Nor did the pelvis yaw seen from it (held in the world, it jumped by the slip:
            # both hip yaws at once, and a robot on 1/600 s physics steps spun on it).
            turn = (s.pelvis_yaw - sup[3]) - (prev.pelvis_yaw - psup[3])
            assert abs(turn) < 1e-3 < abs(offset.theta)
            # Step 1 swings from the measured foot; its successor is planned from its support.
            assert tuple(pg.feet[side]) == pytest.approx(tuple(m))
            assert tuple(pg.base_stance().foot(a.swing_side)) == pytest.approx(tuple(a.landing))
            checked = True
        else:
            assert s.anchor_correction is None
        prev = s
    assert checked
    # Landing targets stay in the world: the later steps land on their footsteps exactly.
    assert pg.feet["left"] == pytest.approx(steps[-1].left)
    assert pg.feet["right"] == pytest.approx(steps[-1].right)


@settings(max_examples=25, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(-0.04, 0.06), st.floats(-0.015, 0.015), st.floats(-0.25, 0.25)),
        min_size=1,
        max_size=8,
    )
)
def test_random_walks_keep_the_planned_zmp_in_the_support_foot(incs) -> None:
    steps = plans.body_path(START, incs)
    _, samples = run(steps)
    ref_m, plan_m = single_support_margins(samples)
    assert ref_m >= 0.015
    assert plan_m >= 0.015


def test_relative_landing_places_the_step_from_the_actual_support_foot() -> None:
    cfg = PatternConfig(landing="relative")
    moved = Stance(compose(START.left, (0.0, 0.0, 0.0)), compose(START.right, (0.01, 0.0, 0.1)))
    pg = PatternGenerator(moved, cfg)
    step = SCENARIOS["straight"][0]  # planned from START
    pg.submit(step)
    for _ in range(250):
        pg.tick()
    want = compose(moved.right, relative(step.left, step.right))
    assert pg.feet["left"] == pytest.approx(want)


def test_milestone_adapter_reads_navigator_milestones() -> None:
    from services.navigator.milestone import Milestone

    stance = Stance(Pose2(0.05, 0.044, 0.0), Pose2(0.0, -0.044, 0.0))
    m = Milestone("left", stance, Pose2(0.025, 0.0, 0.0), Pose2(1.0, 0.0, 0.0), 0.1, True)
    fs = footstep_from_milestone(m)
    assert fs == Footstep("left", stance.left, stance.right)
    assert footstep_from_milestone(replace(m, swing=None)) is None
    assert footstep_from_milestone(None) is None
    with pytest.raises(ValueError):
        Footstep("up", stance.left, stance.right)  # type: ignore[arg-type]


def test_swing_feedback_lands_the_foot_on_its_world_target_despite_support_slip() -> None:
    """The joints realise the swing sole relative to the support sole: with the support foot
    slipped by `slip`, the command must land at P_sup o (M_sup^-1 o target)."""
    step = SCENARIOS["straight"][0]
    slip = Pose2(0.002, 0.001, 0.01)
    for feedback in (True, False):
        pg = PatternGenerator(START, PatternConfig(swing_feedback=feedback))
        pg.submit(step)
        last = None
        while True:
            a = pg.active
            measured = None
            if a is not None and pg.tick_count > a.start + pg.config.n_ds:
                feet = dict(pg.feet)
                feet[a.support_side] = compose(feet[a.support_side], slip)
                measured = Stance(feet["left"], feet["right"])
            s = pg.tick(measured)
            if s.phase == "single":
                last = s
            elif last is not None:
                break
        planned_sup = START.right
        real_sup = compose(planned_sup, slip)
        want = compose(planned_sup, relative(step.left, real_sup)) if feedback else step.left
        assert last.left_sole == pytest.approx((want.x, want.y, 0.0, want.theta), abs=1e-9)


def test_milestone_adapter_reads_wire_milestones() -> None:
    from schemas import Milestone as WireMilestone

    m = WireMilestone(
        t=1.0, i=3, swing="right", left=(0.05, 0.044, 0.0), right=(0.1, -0.044, 0.1),
        com=(0.075, 0.0, 0.05), target=(1.0, 0.0, 0.0), feasible=True, escape=False,
    )  # fmt: skip
    fs = footstep_from_milestone(m)
    assert fs == Footstep("right", Pose2(0.05, 0.044, 0.0), Pose2(0.1, -0.044, 0.1))
    standing = m.model_copy(update={"swing": None})
    assert footstep_from_milestone(standing) is None


def test_tick_takes_an_observation_like_measurement() -> None:
    class Obs:  # what a backend Observation carries
        left_sole = (0.0, 0.044, 0.0, 0.0)
        right_sole = (0.001, -0.044, 0.0, 2 * math.pi + 0.01)  # unwrapped yaw

    step = SCENARIOS["straight"][0]
    pg = PatternGenerator(START)
    pg.submit(step)
    samples = [pg.tick(Obs()) for _ in range(150)]
    started = next(s for s in samples if s.step_started)
    assert started.anchor_correction is not None
    assert started.anchor_correction[2] == pytest.approx(0.01)
    assert -math.pi < pg.feet["right"].theta <= math.pi


@settings(max_examples=30, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.integers(0, 99),  # tick within the step period at which it arrives
            st.sampled_from(["left", "right"]),
            st.floats(-0.04, 0.06),
            st.floats(-0.2, 0.2),
        ),
        min_size=1,
        max_size=10,
    )
)
def test_online_milestones_never_rewrite_a_started_step(events) -> None:
    """Milestones arriving at arbitrary ticks: every step walks the footstep that was next when
    it started, its swing is the trajectory planned at liftoff, and it lands exactly there."""
    pg = PatternGenerator(START)
    n = pg.config.n_step
    schedule = {}
    for j, (offset, swing, dx, dyaw) in enumerate(events):
        schedule[j * n + offset] = (swing, dx, dyaw)
    started: dict[int, Footstep] = {}
    swing_paths: dict[int, list] = {}
    for _ in range((len(events) + 4) * n):
        k = pg.tick_count
        if k in schedule:
            swing, dx, dyaw = schedule[k]
            base = pg.base_stance()
            support = base.right if swing == "left" else base.left
            sign = 1.0 if swing == "left" else -1.0
            land = compose(support, (dx, sign * 0.088, dyaw))
            fs = Footstep(swing, *((land, base.right) if swing == "left" else (base.left, land)))
            pg.submit(fs)
        s = pg.tick()
        if s.step_started:
            assert pg.active is not None
            started[pg.active.index] = pg.active.footstep
        if s.phase == "single":
            sole = s.left_sole if pg.active.swing_side == "left" else s.right_sole
            swing_paths.setdefault(pg.active.index, []).append((s.tick, sole))
        if s.touchdown:
            j = s.step_index if pg.active is None else pg.active.index - 1
            fs = started[j]
            assert tuple(pg.feet[fs.swing]) == pytest.approx(tuple(fs.landing), abs=1e-12)
    # Each swing path is one smooth trajectory ending on its footstep's landing.
    for j, path in swing_paths.items():
        fs = started[j]
        ticks = [t for t, _ in path]
        assert ticks == list(range(ticks[0], ticks[0] + len(ticks)))
        end = path[-1][1]
        assert (end[0], end[1], end[3]) == pytest.approx(tuple(fs.landing), abs=1e-12)


def test_footsteps_wrap_their_yaws_and_refuse_non_finite_poses() -> None:
    fs = Footstep("left", (0.0, 0.044, 3 * math.pi / 2), (0.0, -0.044, -4.0))  # type: ignore[arg-type]
    assert fs.left == Pose2(0.0, 0.044, pytest.approx(-math.pi / 2))
    assert -math.pi < fs.right.theta <= math.pi
    with pytest.raises(ValueError):
        Footstep("left", Pose2(math.nan, 0.0, 0.0), START.right)


def test_a_step_submitted_while_the_zmp_settles_waits_for_it() -> None:
    cfg = PatternConfig(start_delay=0.05, settle_time=0.4)
    steps = SCENARIOS["straight"][:2]
    pg, samples = run(steps[:1], config=cfg, ticks=115)  # step 0 starts at 11, lands at 111
    td = next(s.tick for s in samples if s.touchdown)
    assert pg.tick_count + cfg.ticks(0.05) < td + cfg.ticks(0.4)
    pg.submit(steps[1])
    assert pg.next_start == td + cfg.ticks(0.4)
    for _ in range(300):
        pg.tick()
    assert pg.feet["right"] == pytest.approx(steps[1].right)


def test_the_pelvis_turns_only_in_double_support() -> None:
    _, samples = run(SCENARIOS["turn_180"])
    for a, b in zip(samples, samples[1:], strict=False):
        if a.phase == "single" and b.phase == "single":
            assert b.pelvis_yaw == a.pelvis_yaw  # held while on one foot
    turned = [
        abs(math.remainder(b.pelvis_yaw - a.pelvis_yaw, 2 * math.pi))
        for a, b in zip(samples, samples[1:], strict=False)
        if b.phase == "double"
    ]
    assert max(turned) > 0.0
    last = samples[-1]
    assert last.pelvis_yaw == pytest.approx(mean_yaw(last.left_sole[3], last.right_sole[3]))
    assert abs(math.remainder(last.pelvis_yaw - math.pi, 2 * math.pi)) < 1e-9
