"""Command-line options of `railstep robot` and their checks (no side effects)."""

from __future__ import annotations

import argparse
import ctypes
import ctypes.util
import math
import os
import sys

from planar import Pose2
from robot_sim.registry import backend_names
from schemas.control_link import MAX_COMMAND_LAG_TICKS
from services.common.cli import non_negative_number, positive_number
from services.common.control_link import add_control_link_argument
from services.common.zenoh_config import add_zenoh_arguments
from services.robot.core import COMMAND_TIMEOUT_S, default_stance

DESCRIPTION = "the simulated robot: executes joint commands, publishes its measured state at 200 Hz"


# A simulated robot may wait for its controller: on a busy machine simulated time then slows
# instead of the watchdog cutting into a swing. Only while commands keep coming (answered in
# the last 0.5 s, see pacing and the control link), so a dead or hung controller costs one wait
# and then the watchdog: as long as that window, since a pattern generator descheduled past a
# shorter wait (50 ms until issue 16) left the robot holding its last command mid-swing.
COMMAND_WAIT_S = 0.5
# Lag 0 is strict lockstep: each tick waits for the answer to the state it just sent. One tick
# of lag overlaps the physics step with the pattern generator's work (each tick executes
# exactly the answer to the state one tick back, which the pattern generator computes for that
# tick: its lookahead), so every command is at most one tick old and the stack runs faster.
# Lag 1 by default since its hour soaks stopped falling once the navigator's answers kept their
# robot time at 5x (the pattern generator's AnswerWait): two hours at 4.27x and 4.18x without a
# fall, lockstep's at 3.11x (docs/benchmarks.md). Lag 0 remains for strict lockstep.
COMMAND_LAG_TICKS = 1


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The robot's flags, then the zenoh ones."""
    parser.add_argument("--backend", choices=backend_names(), default="pybullet")
    parser.add_argument(
        "--speed",
        type=non_negative_number,
        default=1.0,
        metavar="F",
        help="simulated time runs F x wall time (default 1 = real time; 0 = as fast as possible)",
    )
    parser.add_argument("--gui", action="store_true", help="PyBullet GUI (needs a display)")
    left, right = default_stance()
    parser.add_argument(
        "--initial-stance",
        type=float,
        nargs=6,
        metavar=("X_L", "Y_L", "YAW_L", "X_R", "Y_R", "YAW_R"),
        default=None,
        help="soles to stand on at start, world m and rad "
        f"(default {left.x:g} {left.y:g} {left.theta:g} {right.x:g} {right.y:g} {right.theta:g})",
    )
    parser.add_argument(
        "--command-timeout",
        type=positive_number,
        default=COMMAND_TIMEOUT_S,
        metavar="S",
        help=f"robot-time s without a fresh command before the watchdog holds "
        f"(default {COMMAND_TIMEOUT_S:g})",
    )
    parser.add_argument(
        "--command-wait",
        type=non_negative_number,
        default=COMMAND_WAIT_S,
        metavar="S",
        help="wall s a tick waits for the command answering a recent state while the pattern "
        f"generator is live; 0 = never wait, a hard real-time robot (default {COMMAND_WAIT_S:g})",
    )
    add_command_lag_argument(
        parser,
        "how many ticks the answering command may lag behind: a tick waits for the answer "
        "to the state this many ticks before the last, so the physics step overlaps the pattern "
        f"generator's work; 0 = strict lockstep (default {COMMAND_LAG_TICKS})",
    )
    parser.add_argument(
        "--no-resume",
        action="store_true",
        help="start at --initial-stance with the clock at 0, even when the bus remembers where "
        "a robot was (by default a robot that (re)starts respawns on the last published soles, "
        "standing, its clock going on)",
    )
    add_control_link_argument(parser, "the robot listens there")
    add_zenoh_arguments(parser, user="robot")


def add_command_lag_argument(parser: argparse.ArgumentParser, help_text: str) -> None:
    """``--command-lag TICKS``: the robot's, and `railstep up`'s that passes it on."""
    parser.add_argument(
        "--command-lag",
        type=int,
        choices=range(0, MAX_COMMAND_LAG_TICKS + 1),
        default=COMMAND_LAG_TICKS,
        metavar="TICKS",
        help=help_text,
    )


def stance_of(args: argparse.Namespace) -> tuple[Pose2, Pose2]:
    """The soles (x, y m, yaw rad, world) `--initial-stance` asks for, else the default."""
    values = getattr(args, "initial_stance", None)
    if values is None:
        return default_stance()
    if not all(math.isfinite(v) for v in values):
        raise ValueError("--initial-stance: values must be finite")
    return Pose2(*values[:3]), Pose2(*values[3:])


def gui_problem(args: argparse.Namespace) -> str | None:
    """Why --gui cannot work here, or None."""
    if not args.gui:
        return None
    if args.backend != "pybullet":
        return f"--gui needs --backend pybullet (got {args.backend})"
    if not sys.platform.startswith("linux"):
        return None
    display = os.environ.get("DISPLAY")
    if not display:
        return "--gui needs a display but DISPLAY is not set: run without --gui, or under xvfb-run"
    if not x_display_opens():
        return f"--gui: cannot connect to the X server at DISPLAY={display}: run without --gui"
    return None


def x_display_opens() -> bool:
    """Whether libX11 opens $DISPLAY. PyBullet's GUI calls exit(1) when it cannot, so ask first."""
    name = ctypes.util.find_library("X11")
    if name is None:
        return False  # PyBullet loads the same library: it could not open a window either
    x11 = ctypes.CDLL(name)
    x11.XOpenDisplay.restype = ctypes.c_void_p
    x11.XOpenDisplay.argtypes = [ctypes.c_char_p]
    x11.XCloseDisplay.argtypes = [ctypes.c_void_p]
    display = x11.XOpenDisplay(None)
    if not display:
        return False
    x11.XCloseDisplay(display)
    return True
