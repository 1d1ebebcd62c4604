"""`railstep robot`: the process shell around `RobotCore` (pacing, lockstep) on ServiceProcess.

One zenoh session; liveliness `railstep/alive/robot` once subscribed. Its controller: the
pattern generator on the control link (services/common/control_link.py) while one is connected
there -- each tick's state sent to it, its command read back -- else over the bus: latest
`railstep/joint/command` kept, `railstep/robot/state` published every 5 ms tick of robot time
while anyone subscribes to it (zenoh's matching status: with the link up, usually nobody).
For the others (services/robot/feed.py) the same state on
`railstep/robot/view` at ROBOT_VIEW_RATE_HZ (the decimated view; of wall time when paced faster
than real time) and every tick's state and joints in blocks on `railstep/robot/ticks` (the
recorder's). Log records from INFO up go to
`railstep/log/robot` stamped with robot time. SIGINT/SIGTERM (or `stop`) end the loop (the
ticks held for the recorder are flushed); ServiceProcess closes the bus.

At start, unless `--no-resume`, the robot asks the bus for the last robot view (a latched key,
see `schemas.keys.LATCHED_KEYS`): if a robot ran before (killed, restarted), this one respawns
standing on its soles with the clock going on, so the walk resumes from where it was rather than
from the origin at time 0.
"""

from __future__ import annotations

import argparse
import logging
import sys
import threading
import time

from planar import Pose2, wrap_angle
from robot_sim.registry import make_backend
from schemas import JOINT_COMMAND_KEY, RESPAWN_KEY, ROBOT_STATE_KEY, RobotState
from schemas.rates import LATCH_QUERY_TIMEOUT_S, ROBOT_VIEW_MAX_PERIOD_S, robot_view_period_s
from services.common.bus import Bus
from services.common.control_link import (
    ControlLinkError,
    LinkServer,
    driver_credential,
    link_path,
)
from services.common.process import ServiceProcess
from services.robot.core import TICK_S, RobotCore
from services.robot.feed import StateFeed
from services.robot.options import DESCRIPTION, add_arguments, gui_problem, stance_of
from services.robot.pacing import LatestSlot, Pacer

__all__ = ["DESCRIPTION", "add_arguments", "run"]
SERVICE = "robot"


def run(args: argparse.Namespace, stop: threading.Event | None = None) -> int:
    """Run the robot until SIGINT/SIGTERM (or `stop` is set); 0 on a clean stop, 2 on a bad
    configuration. Signals are trapped only when called from the main thread."""
    try:
        stance = stance_of(args)
    except ValueError as error:
        print(f"railstep robot: {error}", file=sys.stderr)
        return 2
    if (problem := gui_problem(args)) is not None:
        print(f"railstep robot: {problem}", file=sys.stderr)
        return 2
    try:
        backend = make_backend(args.backend, **({"gui": True} if args.gui else {}))
    except Exception as error:  # pybullet.error when the GUI cannot connect
        print(f"railstep robot: cannot start the {args.backend} backend: {error}", file=sys.stderr)
        return 2
    try:
        core = RobotCore(backend, stance, command_timeout=args.command_timeout)
        pacer = Pacer(args.speed)
        # Built before the banner: its signal handlers are in place once the banner is out.
        proc = ServiceProcess(
            SERVICE,
            args,
            announce=False,
            stop=stop,
            log_clock=lambda: core.t,
            bus_log_level=logging.INFO,
        )
        left, right = core.stance
        print(
            f"railstep robot: backend={args.backend}{' (GUI)' if args.gui else ''} "
            f"speed={'max' if args.speed == 0 else f'{args.speed:g}x'} tick={TICK_S * 1e3:g} ms "
            f"command_timeout={core.command_timeout:g} s stance left={tuple(left)} "
            f"right={tuple(right)} mode={args.mode or 'default'} connect={args.connect} "
            f"listen={args.listen}",
            flush=True,
        )
        with proc:
            if not proc.opened:
                print("railstep robot: stopped before the bus opened", flush=True)
                return 0
            if not args.no_resume:
                core = respawned(proc, core) or core  # the log clock follows: it reads `core`
            link = open_link(proc, args)
            try:
                wall = _loop(proc, core, pacer, args.command_wait, args.command_lag, link)
            finally:
                if link is not None:
                    link.close()
        c = core.counters
        print(
            f"railstep robot: stopped at t={core.t:.3f} s after {c.ticks} ticks in {wall:.2f} s "
            f"({c.ticks / max(wall, 1e-9):.0f} ticks/s); commands accepted={c.accepted} "
            f"stale={c.stale} rejected={c.rejected} deferred={c.deferred}; "
            f"watchdog holds={c.holds}; fresh commands {c.fresh}/{c.commanded} ticks "
            f"({100 * c.fresh_share:.2f}%, state at most one tick old); "
            f"fell behind the pace {pacer.overruns} times; {link_summary(link)}",
            flush=True,
        )
        return 0
    finally:
        backend.close()


def open_link(proc: ServiceProcess, args: argparse.Namespace) -> LinkServer | None:
    """The control link's listening end (`services.common.control_link`), or None when it is
    off or cannot open here (logged: the pattern generator then drives over zenoh)."""
    path = link_path(args)
    if path is None:
        return None
    credential = driver_credential(args)
    if credential is None and not args.insecure:
        proc.log.warning(
            "control link off: no pattern-generator credential in the state directory "
            "(run railstep up, or pass --insecure on an open bus): commands over zenoh"
        )
        return None
    link = LinkServer(path, credential, lag=args.command_lag)
    try:
        link.start()
    except ControlLinkError as error:
        proc.log.warning("control link off: %s: commands over zenoh", error)
        return None
    return link


def link_summary(link: LinkServer | None) -> str:
    """The exit line's account of the control link."""
    if link is None:
        return "control link off"
    return (
        f"control link: {link.commands} commands, {link.pipeline.summary()}; "
        f"{link.dropped_states} states dropped, {link.refused} peers refused, "
        f"{link.rejections.rejected} bad frames"
    )


def respawned(proc: ServiceProcess, core: RobotCore) -> RobotCore | None:
    """A core standing where the last robot was, if the bus remembers one (the latched view,
    `schemas.RESPAWN_KEY`): on its soles' x, y, yaw (world; a lifted sole set down), its clock
    going on from that view's t plus the longest view period (s); None when nobody answers or
    the robot cannot stand there."""
    last = proc.bus.get_latest(RESPAWN_KEY, LATCH_QUERY_TIMEOUT_S)
    if not isinstance(last, RobotState):
        return None
    left, right = (
        Pose2(x, y, wrap_angle(yaw)) for x, y, _z, yaw in (last.left_foot, last.right_foot)
    )
    try:
        new = RobotCore(
            core.backend,
            (left, right),
            command_timeout=core.command_timeout,
            # The view is at most one view period behind the last robot's last state, and that
            # period stretches with the pace the last robot ran at (unknown here): start past
            # the longest, so robot time never runs back across a respawn.
            clock_start=last.t + ROBOT_VIEW_MAX_PERIOD_S,
            respawn=True,
        )
    except ValueError as error:  # UnreachableError: the legs cannot stand on those soles
        proc.log.warning("cannot stand where the last robot was (%s): starting afresh", error)
        core.reset()
        return None
    proc.log.warning(
        "respawned where the last robot was at t=%.3f s: base (%.3f, %.3f) m, yaw %.3f rad%s",
        last.t,
        last.base[0],
        last.base[1],
        last.base[5],
        " (it had fallen: standing it up)" if last.fallen else "",
    )
    return new


def _loop(
    proc: ServiceProcess,
    core: RobotCore,
    pacer: Pacer,
    command_wait: float,
    command_lag: int = 0,
    link: LinkServer | None = None,
) -> float:
    """Tick until the process is asked to stop; returns the wall time spent (s).

    Paced to `pacer`; with `command_wait` > 0 and a controller answering, each tick waits up to
    that long (wall s) for the command answering the state `command_lag` ticks back (lockstep
    at lag 0). The controller is the pattern generator on the control `link` while one is
    connected there (the state goes to it first, before the bus, and the wait polls the
    socket on this thread; the tick executes exactly that answer, never an older or newer
    one: `AnswerPipeline`, whose lag is the link's), else whoever publishes
    `railstep/joint/command` (the newest command is executed)."""
    bus: Bus = proc.bus
    slot = LatestSlot()
    # Everything for the others (services/robot/feed.py), the view's period following the pace.
    feed = StateFeed(bus, robot_view_period_s(pacer.speed))
    bus.subscribe(JOINT_COMMAND_KEY, slot.put)
    proc.announce()  # only now: "robot alive" means it hears commands
    start = time.monotonic()
    try:
        while proc.running:
            if link is not None and link.connected:
                command = link.take()
                slot.take()  # the bus is no driver while the link is: its leftovers are dropped
            else:
                command = slot.take()
            out = core.tick(command, TICK_S)
            linked = link is not None and link.send_state(out.robot_state)  # first: it waits
            if bus.listened(ROBOT_STATE_KEY):  # a controller on the bus, or a tool: ~0.1 ms
                bus.publish(ROBOT_STATE_KEY, out.robot_state)
            feed.tick(out)
            delay = pacer.delay(core.t, time.monotonic())
            if delay > 0:
                proc.wait(delay)
            if command_wait <= 0:
                continue
            if linked and link.live():
                link.wait_for_answer(command_wait)
            elif not linked and slot.controller_live():  # someone answers: wait for it
                slot.wait_for_answer(out.robot_state.t - command_lag * TICK_S, command_wait)
    finally:
        feed.close()
    return time.monotonic() - start
