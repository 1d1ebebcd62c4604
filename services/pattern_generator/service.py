"""`railstep pattern-generator`: the pattern generator as a Zenoh service (thin shell around
PatternGeneratorNode).

Subscribes `railstep/robot/state` (each state is a 5 ms tick of robot time) and
`railstep/milestone`; publishes `railstep/joint/command` after every state and
`railstep/navigator/request` at each step start. Liveliness `railstep/alive/pattern_generator`.
"""

from __future__ import annotations

import argparse
import queue

from schemas import (
    JOINT_COMMAND_KEY,
    MILESTONE_KEY,
    ROBOT_STATE_KEY,
    STEP_REQUEST_KEY,
    JointCommand,
    Message,
    Milestone,
    RobotState,
    StepRequest,
)
from services.common.process import ServiceProcess
from services.common.zenoh_config import add_zenoh_arguments
from services.pattern_generator.feed import CommandFeed
from services.pattern_generator.node import PatternGeneratorNode

SERVICE = "pattern-generator"
POLL_S = 0.05  # how long the loop waits for a message before checking for a stop request


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The service's options: the Zenoh connection."""
    add_zenoh_arguments(parser, user="pattern-generator")


def run(args: argparse.Namespace) -> int:
    """Serve until stopped (SIGINT/SIGTERM); the exit status."""
    node = PatternGeneratorNode()
    events: queue.Queue[Message] = queue.Queue()
    with ServiceProcess(SERVICE, args) as proc:
        proc.bus.subscribe(ROBOT_STATE_KEY, lambda _k, m: events.put(m))
        proc.bus.subscribe(MILESTONE_KEY, lambda _k, m: events.put(m))
        feed = CommandFeed(proc.bus)  # the commands for the others (feed.py)
        try:
            while proc.running:
                try:
                    first = events.get(timeout=POLL_S)
                except queue.Empty:  # the robot is quiet: its commands go to the recorder
                    feed.flush()
                    continue
                for out in handle(node, drain(first, events)):
                    if isinstance(out, JointCommand):
                        proc.bus.publish(JOINT_COMMAND_KEY, out)  # the robot's
                        feed.add(out)
                    else:
                        proc.bus.publish(STEP_REQUEST_KEY, out)
        finally:
            feed.close()
    return 0


def drain(first: Message, events: queue.Queue[Message]) -> list[Message]:
    """`first` and whatever else is queued, in arrival order."""
    batch = [first]
    while True:
        try:
            batch.append(events.get_nowait())
        except queue.Empty:
            return batch


def handle(node: PatternGeneratorNode, batch: list[Message]) -> list[JointCommand | StepRequest]:
    """Messages into the node, in order, except that only the newest robot state is ticked on
    (the node catches up on the robot time in between); the messages to publish."""
    states = [m for m in batch if isinstance(m, RobotState)]
    out: list[JointCommand | StepRequest] = []
    for message in batch:
        if isinstance(message, Milestone):
            node.on_milestone(message)
        elif states and message is states[-1]:
            out.extend(node.on_robot_state(message))
    return out
