"""`railstep navigator`: the navigator as a Zenoh service (thin shell around NavigatorNode).

Its goal memory goes out on the latched `railstep/navigator/goal` whenever it changes; before
it announces itself, a (re)starting navigator reads the memory the last one left there and
goes on with it (`NavigatorNode.resume`), so a crash of the navigator costs a pause, not the
operator's command.
"""

from __future__ import annotations

import argparse
import logging
import queue
import sys
import threading
import time
from collections.abc import Callable

from schemas import (
    HEARTBEAT_KEY,
    HEARTBEAT_TIMEOUT_S,
    MILESTONE_KEY,
    NAVIGATOR_GOAL_KEY,
    PLAN_KEY,
    ROBOT_VIEW_KEY,
    STEER_KEY,
    STEP_REQUEST_KEY,
    STOP_KEY,
    TARGET_KEY,
    WORKSPACE_RADIUS_M,
    Heartbeat,
    Message,
    Milestone,
    NavigatorGoal,
    NavigatorPlan,
    RobotState,
    Steer,
    StepRequest,
    StopCommand,
    Target,
)
from schemas.keys import NAVIGATOR_SERVICE
from schemas.rates import LATCH_QUERY_TIMEOUT_S, NAVIGATOR_GOAL_REFRESH_S
from services.common.bus import Bus
from services.common.cli import positive_number
from services.common.process import ServiceProcess
from services.common.zenoh_config import add_zenoh_arguments
from services.navigator.errors import NavigatorError
from services.navigator.node import DeadMan, NavigatorNode, TargetRejected
from services.navigator.params import NavigatorParams
from services.navigator.plan import PlanInput, build_plan
from services.navigator.planner import Navigator
from services.navigator.robot_params import robot_navigator_params

PLAN_THREAD_SLICE_S = 0.001  # GIL switch interval while the plan thread builds (s)
TICK_S = 0.02  # dead-man and stick-timeout resolution: well under their 0.5 s timeouts

# Where each message the node returns is published.
REPLY_KEYS: dict[type[Message], str] = {Milestone: MILESTONE_KEY, StopCommand: STOP_KEY}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The navigator's flags: workspace radius (m), dead-man timeout (s), zenoh's."""
    parser.add_argument(
        "--workspace-radius",
        type=positive_number,
        default=WORKSPACE_RADIUS_M,
        help="m from the origin",
    )
    parser.add_argument(
        "--deadman-timeout",
        type=positive_number,
        default=HEARTBEAT_TIMEOUT_S,
        help="s of operator silence",
    )
    add_zenoh_arguments(parser, user="navigator")


def run(args: argparse.Namespace) -> int:
    """Serve until SIGINT/SIGTERM: the node's inputs from the bus, its milestones and stops out."""
    node = NavigatorNode(
        robot_navigator_params(), args.workspace_radius, DeadMan(args.deadman_timeout)
    )
    events: queue.Queue[tuple[str, Message]] = queue.Queue()
    with ServiceProcess(NAVIGATOR_SERVICE, args, announce=False) as proc:
        for key in (TARGET_KEY, STOP_KEY, STEER_KEY, HEARTBEAT_KEY, STEP_REQUEST_KEY):
            proc.bus.subscribe(key, lambda k, m: events.put((k, m)))
        proc.bus.subscribe(ROBOT_VIEW_KEY, lambda _k, m: node.on_robot_state(m), latest_only=True)
        # The plan thread would hold the GIL in 5 ms slices (the default): a stick's answer
        # must not wait behind it.
        sys.setswitchinterval(PLAN_THREAD_SLICE_S)
        planner = PlanPublisher(
            lambda plan: proc.bus.publish(PLAN_KEY, plan), node.params, node.arrival_tol, proc.log
        )
        memory = GoalMemory(proc.bus, proc.log)
        publish_replies(proc, memory.resume(node, time.monotonic()))
        memory.update(node, time.monotonic())
        proc.announce()  # only now, resumed: /health and the others see a navigator at work
        while proc.running:
            try:
                _key, message = events.get(timeout=TICK_S)
            except queue.Empty:
                message = None
            if serve_one(proc, node, message):
                planner.submit(node.plan_input())
            memory.update(node, time.monotonic())
        planner.close()
    return 0


def serve_one(proc: ServiceProcess, node: NavigatorNode, message: Message | None) -> bool:
    """``message`` (None: only the periodic checks) into ``node``, its replies published;
    whether a step was decided (a new plan to build). A refused event is logged, not fatal."""
    try:
        replies = handle(node, message, time.monotonic())
    except TargetRejected as error:
        proc.log.warning("target refused: %s", error)
        return False
    except NavigatorError as error:  # e.g. measured feet no step could produce
        proc.log.warning("cannot answer %s: %s", type(message).__name__, error)
        return False
    publish_replies(proc, replies)
    return any(isinstance(reply, Milestone) for reply in replies)


def publish_replies(proc: ServiceProcess, replies: list[Message]) -> None:
    """Each message the node returned, on its key (REPLY_KEYS)."""
    for reply in replies:
        proc.bus.publish(REPLY_KEYS[type(reply)], reply)


class GoalMemory:
    """The node's goal memory on the latched NAVIGATOR_GOAL_KEY: read once at start, then
    published whenever it changes, stamped with the wall clock (which the next navigator
    compares with its own to tell the memory's age), and republished unchanged, the same
    stamp included, every NAVIGATOR_GOAL_REFRESH_S: a put lost or a latch that restarts costs
    the memory for at most that long, and a refresh never makes a held stick look younger."""

    def __init__(self, bus: Bus, log: logging.Logger) -> None:
        self._bus, self._log = bus, log
        self._published: NavigatorGoal | None = None  # unstamped (t = 0)
        self._message: NavigatorGoal | None = None  # as published, stamped
        self._sent_at = 0.0  # when it was last put (s, monotonic)

    def resume(self, node: NavigatorNode, now: float) -> list[Message]:
        """Hand ``node`` the memory the latches hold (waits up to LATCH_QUERY_TIMEOUT_S);
        the messages to publish."""
        goal = self._bus.get_latest(NAVIGATOR_GOAL_KEY, LATCH_QUERY_TIMEOUT_S)
        if not isinstance(goal, NavigatorGoal):
            return []
        age = max(0.0, time.time() - goal.t)
        try:
            replies = node.resume(goal, age, now)
        except TargetRejected as error:
            self._log.warning("cannot resume the last navigator's goal: %s", error)
            return []
        self._log.warning("resumed the last navigator's goal (%.1f s old): %s", age, goal)
        return replies

    def update(self, node: NavigatorNode, now: float) -> None:
        """Publish the node's memory if it changed since the last publication, else again
        as it was once NAVIGATOR_GOAL_REFRESH_S has passed since the last put (``now``: s,
        monotonic)."""
        goal = node.goal(0.0)
        if goal != self._published or self._message is None:
            self._published = goal
            self._message = goal.model_copy(update={"t": time.time()})
        elif now - self._sent_at < NAVIGATOR_GOAL_REFRESH_S:
            return
        self._bus.publish(NAVIGATOR_GOAL_KEY, self._message)
        self._sent_at = now


class PlanPublisher:
    """Builds and publishes the plan on its own thread: planning steps ahead takes ~10 ms,
    which the event loop must not spend before its next stick or step request. One slot:
    a decision made while a plan is being built replaces the one waiting."""

    def __init__(
        self,
        publish: Callable[[NavigatorPlan], None],
        params: NavigatorParams,
        arrival_tol: float,
        log: logging.Logger,
    ) -> None:
        self._publish, self._params, self._log = publish, params, log
        self._navigator = Navigator(params, arrival_tol=arrival_tol)  # scratch, this thread's
        self._slot: PlanInput | None = None
        self._closed = False
        self._changed = threading.Condition()
        self._thread = threading.Thread(target=self._run, name="plan", daemon=True)
        self._thread.start()

    def submit(self, source: PlanInput | None) -> None:
        """Plan from ``source`` on the planning thread (the newest wins; None: nothing to plan)."""
        if source is None:
            return
        with self._changed:
            self._slot = source
            self._changed.notify()

    def close(self) -> None:
        """Stop the planning thread (waits up to 2 s)."""
        with self._changed:
            self._closed = True
            self._changed.notify()
        self._thread.join(2.0)

    def _run(self) -> None:
        while True:
            with self._changed:
                self._changed.wait_for(lambda: self._slot is not None or self._closed)
                if self._closed:
                    return
                source, self._slot = self._slot, None
            assert source is not None
            try:
                self._publish(build_plan(source, self._navigator, self._params))
            except Exception:  # a plan is for showing: never let it end the service
                self._log.exception("cannot build or publish the plan of step %s", source.i)


def handle(node: NavigatorNode, message: Message | None, now: float) -> list[Message]:
    """One event into the node, then its periodic checks (a stream of sticks must not starve
    the dead-man); the messages to publish (see REPLY_KEYS)."""
    replies: list[Message] = []
    match message:
        case Target():
            replies = node.on_target(message)
        case Steer():
            replies = node.on_steer(message, now)
        case StopCommand():
            replies = node.on_stop(message)
        case Heartbeat():
            replies = node.on_heartbeat(message, now)
        case StepRequest():
            replies = node.on_step_request(message)
        case RobotState():
            node.on_robot_state(message)
    return replies + node.on_tick(now)
