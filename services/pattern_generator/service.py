"""`railstep pattern-generator`: the pattern generator as a Zenoh service (thin shell around
PatternGeneratorNode).

Its robot: on the control link (`services.common.control_link`) when the robot listens there on
this host -- each tick's state in, its joint command (or an idle frame when it has none) out,
on this process's main thread -- else over the bus: subscribes `railstep/robot/state` (each
state is a 5 ms tick of robot time) and publishes `railstep/joint/command` after every state.
Either way every command sent also goes to the recorder in blocks (feed.py). The bus
subscription is dropped while the link is up and taken again when it goes down; the
link is retried every RECONNECT_S. Always over the bus: `railstep/milestone` in,
`railstep/navigator/request` out at each step start. Liveliness
`railstep/alive/pattern_generator`.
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
from services.common.bus import Bus, Subscription
from services.common.control_link import (
    LinkClient,
    add_control_link_argument,
    driver_credential,
    link_path,
)
from services.common.process import ServiceProcess
from services.common.zenoh_config import add_zenoh_arguments
from services.pattern_generator.feed import CommandFeed
from services.pattern_generator.node import PatternGeneratorNode

SERVICE = "pattern-generator"
POLL_S = 0.05  # how long the loop waits for a message before checking for a stop request


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The service's options: the control link, the Zenoh connection."""
    add_control_link_argument(parser, "the pattern generator connects there")
    add_zenoh_arguments(parser, user="pattern-generator")


class BusStates:
    """The `railstep/robot/state` subscription into ``events``, held only while needed."""

    def __init__(self, bus: Bus, events: queue.Queue[Message]) -> None:
        self._bus, self._events = bus, events
        self._subscription: Subscription | None = None

    def open(self) -> None:
        """Subscribe (if not already)."""
        if self._subscription is None:
            self._subscription = self._bus.subscribe(
                ROBOT_STATE_KEY, lambda _k, m: self._events.put(m)
            )

    def close(self) -> None:
        """Unsubscribe, and drop the states still queued: the link's are newer."""
        if self._subscription is None:
            return
        self._subscription.close()
        self._subscription = None
        for message in drain_waiting(self._events):
            if not isinstance(message, RobotState):
                self._events.put(message)


def run(args: argparse.Namespace) -> int:
    """Serve until stopped (SIGINT/SIGTERM); the exit status."""
    node = PatternGeneratorNode()
    events: queue.Queue[Message] = queue.Queue()
    path = link_path(args)
    link = None if path is None else LinkClient(path, driver_credential(args))
    with ServiceProcess(SERVICE, args) as proc:
        states = BusStates(proc.bus, events)
        states.open()
        proc.bus.subscribe(MILESTONE_KEY, lambda _k, m: events.put(m))
        feed = CommandFeed(proc.bus)  # the commands for the others (feed.py)
        try:
            while proc.running:
                if link is not None and link.connect():
                    states.close()
                    serve_link(node, link, events, proc.bus, feed)
                else:
                    states.open()
                    serve_bus(node, events, proc.bus, feed)
        finally:
            feed.close()
            if link is not None:
                link.close()
    return 0


def serve_bus(
    node: PatternGeneratorNode, events: queue.Queue[Message], bus: Bus, feed: CommandFeed
) -> None:
    """One turn over the bus: wait up to POLL_S for messages, answer them on the bus (the
    commands into `feed` too)."""
    node.set_lookahead(0)  # the robot over the bus executes the newest command
    try:
        first = events.get(timeout=POLL_S)
    except queue.Empty:  # the robot is quiet: its commands go to the recorder
        feed.flush()
        return
    for out in handle(node, [first, *drain_waiting(events)]):
        if isinstance(out, JointCommand):
            bus.publish(JOINT_COMMAND_KEY, out)  # the robot's
            feed.add(out)
        else:
            bus.publish(STEP_REQUEST_KEY, out)


def serve_link(
    node: PatternGeneratorNode,
    link: LinkClient,
    events: queue.Queue[Message],
    bus: Bus,
    feed: CommandFeed,
) -> None:
    """One turn on the control link: wait up to POLL_S for states, take the milestones that
    came meanwhile, then answer every state that came, in order, none skipped (the robot
    executes exactly the answer to the state its command lag back: `AnswerPipeline`): with
    its command, or an idle frame when it has none. Step requests go on the bus, the
    commands sent into `feed` too."""
    node.set_lookahead(link.lag)  # the robot's command lag: answer for the tick that executes
    link.wait(POLL_S)
    states = link.receive_states()
    if not states:  # the robot is quiet: its commands go to the recorder
        feed.flush()
    for message in drain_waiting(events):  # milestones (no bus states while the link is up)
        if isinstance(message, Milestone):
            node.on_milestone(message)
    for state in states:
        commanded = False
        for out in node.on_robot_state(state):
            if isinstance(out, JointCommand):
                if link.send_command(out):
                    commanded = True
                    feed.add(out)
            else:
                bus.publish(STEP_REQUEST_KEY, out)
        if not commanded:
            link.send_idle(state.t)


def drain_waiting(events: queue.Queue[Message]) -> list[Message]:
    """Whatever is queued, in arrival order, without waiting (this loop is its only reader:
    what `empty` says is there stays there)."""
    batch = []
    while not events.empty():  # not get_nowait's Empty: it raised on every 5 ms tick
        batch.append(events.get_nowait())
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
