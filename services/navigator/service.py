"""`railstep navigator`: the navigator as a Zenoh service (thin shell around NavigatorNode)."""

from __future__ import annotations

import argparse
import queue
import time

from schemas import (
    HEARTBEAT_KEY,
    HEARTBEAT_TIMEOUT_S,
    MILESTONE_KEY,
    PLAN_KEY,
    ROBOT_STATE_KEY,
    STEER_KEY,
    STEP_REQUEST_KEY,
    STOP_KEY,
    TARGET_KEY,
    WORKSPACE_RADIUS_M,
    Heartbeat,
    Message,
    Milestone,
    RobotState,
    Steer,
    StepRequest,
    StopCommand,
    Target,
)
from schemas.keys import NAVIGATOR_SERVICE
from services.common.process import ServiceProcess
from services.common.zenoh_config import add_zenoh_arguments
from services.navigator.node import DeadMan, NavigatorNode, TargetRejected
from services.navigator.robot_params import robot_navigator_params

TICK_S = 0.02  # dead-man and stick-timeout resolution: well under their 0.5 s timeouts

# Where each message the node returns is published.
REPLY_KEYS: dict[type[Message], str] = {Milestone: MILESTONE_KEY, StopCommand: STOP_KEY}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--workspace-radius", type=float, default=WORKSPACE_RADIUS_M, help="m from the origin"
    )
    parser.add_argument(
        "--deadman-timeout", type=float, default=HEARTBEAT_TIMEOUT_S, help="s of operator silence"
    )
    add_zenoh_arguments(parser)


def run(args: argparse.Namespace) -> int:
    node = NavigatorNode(
        robot_navigator_params(), args.workspace_radius, DeadMan(args.deadman_timeout)
    )
    events: queue.Queue[tuple[str, Message]] = queue.Queue()
    with ServiceProcess(NAVIGATOR_SERVICE, args, announce=False) as proc:
        for key in (TARGET_KEY, STOP_KEY, STEER_KEY, HEARTBEAT_KEY, STEP_REQUEST_KEY):
            proc.bus.subscribe(key, lambda k, m: events.put((k, m)))
        proc.bus.subscribe(ROBOT_STATE_KEY, lambda _k, m: node.on_robot_state(m), latest_only=True)
        proc.announce()  # only now: the api answers our token with the goal to resume
        while proc.running:
            try:
                key, message = events.get(timeout=TICK_S)
            except queue.Empty:
                key, message = "", None
            try:
                replies = handle(node, message, time.monotonic())
            except TargetRejected as error:
                proc.log.warning("target refused: %s", error)
                continue
            for reply in replies:
                proc.bus.publish(REPLY_KEYS[type(reply)], reply)
            if any(isinstance(reply, Milestone) for reply in replies):
                # after the milestone, which the pattern generator waits for
                proc.bus.publish(PLAN_KEY, node.plan())
    return 0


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
            node.on_heartbeat(message, now)
        case StepRequest():
            replies = node.on_step_request(message)
        case RobotState():
            node.on_robot_state(message)
    return replies + node.on_tick(now)
