"""`railstep robot`: the process shell around `RobotCore` (bus, pacing, signals).

One zenoh session; liveliness `railstep/alive/robot`; latest `railstep/joint/command` kept;
`railstep/robot/state` and `railstep/joint/state` published every 5 ms tick of robot time.
SIGINT/SIGTERM end the loop; the bus closes on leaving its `with` block.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
import time

from robot_sim.registry import make_backend
from schemas import JOINT_COMMAND_KEY, JOINT_STATE_KEY, ROBOT_STATE_KEY
from services.common.bus import ZenohBus
from services.common.bus_log import BusLogHandler
from services.robot.core import TICK_S, RobotCore
from services.robot.options import DESCRIPTION, add_arguments, gui_problem, stance_of
from services.robot.pacing import LatestSlot, Pacer
from services.robot.startup import open_bus

__all__ = ["DESCRIPTION", "add_arguments", "run"]
SERVICE = "robot"


def run(args: argparse.Namespace, stop: threading.Event | None = None) -> int:
    """Run the robot until SIGINT/SIGTERM (or `stop` is set); 0 on a clean stop, 2 on a bad
    configuration. Signals are trapped only when called from the main thread."""
    if not logging.getLogger().handlers:
        logging.basicConfig(level=logging.INFO, format="robot %(levelname)s %(name)s: %(message)s")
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
    stop = stop or threading.Event()
    previous = {}
    if threading.current_thread() is threading.main_thread():  # only there can Python trap them
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, lambda *_: stop.set())
    try:
        core = RobotCore(backend, stance, command_timeout=args.command_timeout)
        left, right = core.stance
        print(
            f"railstep robot: backend={args.backend}{' (GUI)' if args.gui else ''} "
            f"speed={'max' if args.speed == 0 else f'{args.speed:g}x'} tick={TICK_S * 1e3:g} ms "
            f"command_timeout={core.command_timeout:g} s stance left={tuple(left)} "
            f"right={tuple(right)} mode={args.mode or 'default'} connect={args.connect} "
            f"listen={args.listen}",
            flush=True,
        )
        opened = open_bus(args, stop)
        if opened is None:
            print("railstep robot: stopped before the bus opened", flush=True)
            return 0
        with opened as bus:
            handler = BusLogHandler(bus, SERVICE, clock=lambda: core.t, level=logging.INFO)
            logging.getLogger("railstep").addHandler(handler)
            try:
                pacer = Pacer(args.speed)
                wall = _loop(bus, core, pacer, stop, args.command_wait, args.command_lag)
            finally:
                logging.getLogger("railstep").removeHandler(handler)
        c = core.counters
        print(
            f"railstep robot: stopped at t={core.t:.3f} s after {c.ticks} ticks in {wall:.2f} s "
            f"({c.ticks / max(wall, 1e-9):.0f} ticks/s); commands accepted={c.accepted} "
            f"stale={c.stale} rejected={c.rejected} deferred={c.deferred}; "
            f"watchdog holds={c.holds}; "
            f"fell behind the pace {pacer.overruns} times",
            flush=True,
        )
        return 0
    finally:
        backend.close()
        for sig, handler_ in previous.items():
            signal.signal(sig, handler_)


def _loop(
    bus: ZenohBus,
    core: RobotCore,
    pacer: Pacer,
    stop: threading.Event,
    command_wait: float,
    command_lag: int = 0,
) -> float:
    """Tick until `stop` is set; returns the wall time spent (s)."""
    slot = LatestSlot()
    with bus.declare_liveliness(SERVICE), bus.subscribe(JOINT_COMMAND_KEY, slot.put):
        start = time.monotonic()
        while not stop.is_set():
            out = core.tick(slot.take(), TICK_S)
            bus.publish(ROBOT_STATE_KEY, out.robot_state)
            bus.publish(JOINT_STATE_KEY, out.joint_state)
            delay = pacer.delay(core.t, time.monotonic())
            if delay > 0:
                stop.wait(delay)
            if command_wait > 0 and slot.controller_live():  # someone answers: wait for it
                slot.wait_for_answer(out.robot_state.t - command_lag * TICK_S, command_wait)
        return time.monotonic() - start
