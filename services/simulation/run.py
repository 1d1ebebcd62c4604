"""Navigator -> pattern generator -> robot backend in one process, one scenario."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

from planar import Stance
from schemas import JOINT_COMMAND_KEY, JOINT_STATE_KEY, MILESTONE_KEY, ROBOT_STATE_KEY, Message
from services.common.mcap_log import seconds_to_ns
from services.navigator.milestone import Milestone
from services.navigator.node import milestone_message
from services.navigator.planner import Navigator
from services.navigator.scenario import PlannedScenario
from services.pattern_generator.acceptance import MIN_STEP, negligible_step
from services.pattern_generator.footstep import footstep_from_milestone
from services.robot.messages import (
    joint_command_message,
    joint_state_message,
    robot_state_message,
)
from services.simulation.summary import SummaryCollector
from services.simulation.walk import StepRequest, TickRecord, walk

IDLE_AFTER_LAST_S = 1.0  # standing this long after the last step ends the run
Record = Callable[[str, Message], None]  # (key, message) for each message of the run


def simulate(
    scenario: PlannedScenario,
    backend,
    *,
    record: Record | None = None,
    realtime: bool = False,
    max_time: float = 300.0,
) -> dict[str, Any]:
    """Walk the scenario on `backend`; the summary (see SummaryCollector)."""
    collector = SummaryCollector(scenario)
    navigator = Navigator(scenario.params)
    record = record or (lambda _key, _message: None)
    wall_start = time.perf_counter()
    result = walk(
        backend,
        milestone_source(navigator, scenario, record, collector),
        start=scenario.initial,
        max_time=max_time,
        idle_time=IDLE_AFTER_LAST_S,
        on_tick=tick_recorder(record, collector, wall_start if realtime else None),
        keep_records=False,
    )
    return collector.summary(result, time.perf_counter() - wall_start)


def milestone_source(navigator: Navigator, scenario: PlannedScenario, record: Record,
                     collector: SummaryCollector):  # fmt: skip
    """Step i = k + 1 aims at targets[k] (the last one then held), like `railstep plan`; the
    walk ends after the scenario's steps or once the robot stands at the last target.

    What is recorded is what the walk takes: a step too small to take (see `as_taken`) is
    published as the standing answer it is, as the `plan` contract has it (`swing` null)."""

    def source(request: StepRequest):
        """The navigator's milestone for step request.step_index + 1 (None: the run is over)."""
        i = request.step_index + 1
        if i > scenario.steps:
            return None
        navigator.set_target(scenario.targets[min(i, len(scenario.targets)) - 1])
        milestone = as_taken(navigator.next_milestone(request.base), request.base)
        record(MILESTONE_KEY, milestone_message(i, milestone, request.t))
        collector.on_milestone(i, milestone)
        return milestone if milestone.swing is not None else None

    return source


def as_taken(milestone: Milestone, base: Stance) -> Milestone:
    """`milestone` as the walk takes it from the feet `base` (world): one moving its foot less
    than the walk's MIN_STEP stands (the measured feet never sit exactly on the goal, so at the
    goal the navigator keeps answering millimetre steps), so it becomes a standing milestone,
    swing None and the feet where they are."""
    fs = footstep_from_milestone(milestone)
    if fs is None or not negligible_step(fs, base, MIN_STEP):
        return milestone
    return dataclasses.replace(milestone, swing=None, stance=base)


def tick_recorder(record: Record, collector: SummaryCollector, wall_start: float | None):
    """Per tick: the command and the measured states; paced to the wall clock when
    `wall_start` is given."""
    seq = 0

    def on_tick(tick: TickRecord) -> None:
        """Record one tick's command and states; wait for the wall clock if ahead of it."""
        nonlocal seq
        obs, sample = tick.obs, tick.sample
        walking, step = sample.phase != "stand", max(0, sample.step_index + 1)
        record(
            JOINT_COMMAND_KEY,
            joint_command_message(obs.t, tick.q_cmd, seq, step=step, walking=walking),
        )
        state = robot_state_message(obs, step=step, walking=walking)
        record(ROBOT_STATE_KEY, state)
        record(JOINT_STATE_KEY, joint_state_message(obs))
        collector.on_state(state)
        seq += 1
        if wall_start is not None and (ahead := obs.t - (time.perf_counter() - wall_start)) > 0:
            time.sleep(ahead)

    return on_tick


def mcap_recorder(writer) -> Record:
    """Record into an McapLogWriter on the simulated clock (log time = the message's stamp)."""
    return lambda key, message: writer.write(key, message, log_time_ns=seconds_to_ns(message.t))
