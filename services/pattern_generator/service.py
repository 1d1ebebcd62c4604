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
import logging
import queue
import time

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

logger = logging.getLogger("railstep.pattern_generator")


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
        answers = AnswerWait(events)
        try:
            while proc.running:
                if link is not None and link.connect():
                    states.close()
                    serve_link(node, link, events, proc.bus, feed, answers)
                else:
                    states.open()
                    serve_bus(node, events, proc.bus, feed)
        finally:
            feed.close()
            if link is not None:
                link.close()
            answers.report()
    return 0


class AnswerWait:
    """Gives the navigator the robot time it has at real time, at any robot speed.

    A step request made mid-walk must be answered within the node's `answer_budget_s` of
    robot time (0.04 s) or the next step waits behind a stop, and the later its answer within
    that budget, the less notice the preview control has of the step (its ZMP margin shrinks
    with the notice: acceptance.py). At real time a navigator answering in 2 ms of wall time
    answers in 2 ms of robot time; on a robot paced at 5x the same answer took 10 ms of robot
    time (0.031 s at the 99th percentile of the lockstep hour soak at 3.8x, 14 of its 6015
    answers past 0.045 s). So while an answer is missing, a state is held (and with it the
    robot, which waits for its command) until the milestone comes or the wall time since the
    request catches up with the robot time since it, at most `answer_budget_s`: the robot
    runs at real time until the answer is in. At real time the two clocks keep together and
    nothing waits. Milestones only arrive on ``events`` while the control link is up.
    """

    def __init__(self, events: queue.Queue[Message]) -> None:
        self._events = events
        self._asked: tuple[int, float] | None = None  # (step index, monotonic s) of a request
        self.waits = 0  # states held for a milestone
        self.waited_s = 0.0  # wall s they were held, in all
        self.missed = 0  # answers still missing when the budget had passed in wall time too

    def asked(self, i: int) -> None:
        """A step request for step ``i`` went out now."""
        self._asked = (i, time.monotonic())

    def wait(self, node: PatternGeneratorNode, t: float) -> None:
        """Before ``node`` answers the state of robot time ``t`` (s): while the last request's
        milestone is missing, take milestones from the queue until it is in, at most until
        the wall time since the request reaches the robot time since it (capped at the
        budget)."""
        request, asked = node.unanswered, self._asked
        if request is None or asked is None or asked[0] != request[0]:
            return
        behind = t - request[1]  # robot s since the request
        deadline = asked[1] + min(behind, node.answer_budget_s)
        started = time.monotonic()
        if deadline <= started:
            if behind >= node.answer_budget_s:
                self.missed += 1
                self._asked = None  # given up: the milestone, when it comes, is deferred
            return
        self.waits += 1
        while node.unanswered is not None and (remaining := deadline - time.monotonic()) > 0:
            try:
                message = self._events.get(timeout=remaining)
            except queue.Empty:
                break
            if isinstance(message, Milestone):
                node.on_milestone(message)
        self.waited_s += time.monotonic() - started

    def report(self) -> None:
        """Log how often and how long the robot was held for the navigator."""
        logger.info(
            "held %d states for the navigator's answer (%.3f s of wall time in all); "
            "%d answers came later than their budget",
            self.waits,
            self.waited_s,
            self.missed,
        )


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
    answers: AnswerWait,
) -> None:
    """One turn on the control link: wait up to POLL_S for states, take the milestones that
    came meanwhile, then answer every state that came, in order, none skipped (the robot
    executes exactly the answer to the state its command lag back: `AnswerPipeline`): with
    its command, or an idle frame when it has none. Step requests go on the bus, the
    commands sent into `feed` too; while a step request is unanswered, a state whose robot
    time has run ahead of the wall time since the request waits for the milestone first
    (`answers`)."""
    node.set_lookahead(link.lag)  # the robot's command lag: answer for the tick that executes
    link.wait(POLL_S)
    states = link.receive_states()
    if not states:  # the robot is quiet: its commands go to the recorder
        feed.flush()
    for message in drain_waiting(events):  # milestones (no bus states while the link is up)
        if isinstance(message, Milestone):
            node.on_milestone(message)
    for state in states:
        answers.wait(node, state.t)
        commanded = False
        for out in node.on_robot_state(state):
            if isinstance(out, JointCommand):
                if link.send_command(out):
                    commanded = True
                    feed.add(out)
            else:
                bus.publish(STEP_REQUEST_KEY, out)
                answers.asked(out.i)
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
