"""The keyboard operator's pure core: keys, frames, step size, stop/quit, the screen text."""

import math

import pytest

from operator_cli.heartbeat import heartbeat
from operator_cli.keyboard.core import OperatorCore
from operator_cli.keyboard.decoding import KeyDecoder
from operator_cli.keyboard.screen import NO_TARGET_TEXT, render
from planar import Pose2
from schemas import (
    STOP_KEY,
    TARGET_KEY,
    LogRecord,
    RobotState,
    StopCommand,
    Target,
    decode,
    encode,
)
from services.common.key_bindings import (
    ANGULAR_STEP_INCREMENT_RAD,
    DEFAULT_STEP_LEVEL,
    LINEAR_STEP_INCREMENT_M,
    MAX_LEAD_M,
    MAX_STEP_LEVEL,
    MIN_STEP_LEVEL,
    Command,
    command_for,
)
from tests.messages import standing_state

YAW = math.pi / 2  # the robot faces world +y: robot forward = world +y, robot left = world -x


def robot_state(x=1.0, y=2.0, yaw=YAW, *, fallen=False, walking=False, step=7) -> RobotState:
    return standing_state(x, y, yaw, cop=(x, y), fallen=fallen, step=step, walking=walking)


def core_with_robot(**kwargs) -> OperatorCore:
    core = OperatorCore()
    core.on_robot_state(robot_state(**kwargs), received_at=10.0)
    return core


def sent_target(core: OperatorCore, token: str, t: float = 5.0) -> Target:
    reaction = core.press(token, t)
    assert not reaction.quit
    assert len(reaction.messages) == 1
    key, message = reaction.messages[0]
    assert key == TARGET_KEY and isinstance(message, Target)
    assert message.frame == "world" and message.source == "operator" and message.t == t
    # What the shell publishes must survive the wire codec unchanged.
    assert decode(TARGET_KEY, encode(message)) == message
    return message


def pose_of(target: Target) -> tuple[float, float, float]:
    return (target.x, target.y, target.theta)


STEP = DEFAULT_STEP_LEVEL * LINEAR_STEP_INCREMENT_M
TURN = DEFAULT_STEP_LEVEL * ANGULAR_STEP_INCREMENT_RAD


# With the robot yawed +90 deg at (1, 2): every key's world-frame effect.
@pytest.mark.parametrize(
    ("tokens", "expected"),
    [
        (["i", "UP"], (1.0, 2.0 + STEP, YAW)),
        (["k", "DOWN"], (1.0, 2.0 - STEP, YAW)),
        (["j", "LEFT"], (1.0 - STEP, 2.0, YAW)),
        (["l", "RIGHT"], (1.0 + STEP, 2.0, YAW)),
        (["u", "U"], (1.0, 2.0, YAW + TURN)),
        (["o", "O"], (1.0, 2.0, YAW - TURN)),
    ],
)
def test_first_move_is_relative_to_the_measured_base_in_the_robot_frame(tokens, expected):
    for token in tokens:
        target = sent_target(core_with_robot(), token)
        assert pose_of(target) == pytest.approx(expected, abs=1e-12), token


def test_later_moves_are_relative_to_the_current_target_not_the_base():
    core = core_with_robot()
    sent_target(core, "u")  # heading yaw + turn, still at (1, 2)
    # The robot has not moved, but the next step follows the target's heading.
    core.on_robot_state(robot_state(x=1.3, y=1.8, yaw=0.0), received_at=11.0)
    target = sent_target(core, "i")
    heading = YAW + TURN
    assert pose_of(target) == pytest.approx(
        (1.0 + STEP * math.cos(heading), 2.0 + STEP * math.sin(heading), heading), abs=1e-12
    )
    target = sent_target(core, "j")  # left of that heading
    assert pose_of(target) == pytest.approx(
        (
            1.0 + STEP * (math.cos(heading) - math.sin(heading)),
            2.0 + STEP * (math.sin(heading) + math.cos(heading)),
            heading,
        ),
        abs=1e-12,
    )
    assert core.targets_sent == 3


def test_turning_wraps_the_heading_to_minus_pi_pi():
    core = core_with_robot(yaw=math.pi - 0.05)
    target = sent_target(core, "u")
    assert target.theta == pytest.approx(-math.pi + TURN - 0.05, abs=1e-12)
    core = core_with_robot(yaw=-math.pi + 0.05)
    target = sent_target(core, "o")
    assert target.theta == pytest.approx(math.pi - TURN + 0.05, abs=1e-12)
    assert -math.pi < Pose2(0, 0, -math.pi).wrapped().theta <= math.pi


def test_turning_round_and_back_returns_to_the_same_pose():
    core = core_with_robot()
    for _ in range(40):  # 8 rad: well past +-pi
        sent_target(core, "u")
    for _ in range(40):
        target = sent_target(core, "o")
    assert pose_of(target) == pytest.approx((1.0, 2.0, YAW), abs=1e-9)


def test_no_move_without_a_target_or_a_robot_state():
    core = OperatorCore()
    for token in ["i", "k", "j", "l", "u", "o", "UP"]:
        reaction = core.press(token, 1.0)
        assert reaction.messages == () and not reaction.quit
    assert core.target is None
    assert "no robot state" in core.notice


def test_step_size_bounds_and_effect():
    core = core_with_robot()
    assert (core.linear_step_m, core.angular_step_rad) == pytest.approx((0.1, 0.2))
    for _ in range(30):
        assert core.press("+", 1.0).messages == ()
    assert core.step_level == MAX_STEP_LEVEL
    assert (core.linear_step_m, core.angular_step_rad) == pytest.approx((0.5, 1.0))
    assert "limit" in core.notice
    target = sent_target(core, "i")
    assert target.y == pytest.approx(2.5)
    for _ in range(30):
        core.press("-", 1.0)
    assert core.step_level == MIN_STEP_LEVEL
    assert (core.linear_step_m, core.angular_step_rad) == pytest.approx((0.05, 0.1))
    core.press("=", 1.0)  # '+' without shift
    assert core.step_level == MIN_STEP_LEVEL + 1
    core.press("_", 1.0)
    assert core.step_level == MIN_STEP_LEVEL
    assert OperatorCore(step_level=99).step_level == MAX_STEP_LEVEL
    assert OperatorCore(step_level=-3).step_level == MIN_STEP_LEVEL


def test_space_stops_and_clears_the_target():
    core = core_with_robot()
    sent_target(core, "i")
    reaction = core.press(" ", 3.5)
    assert not reaction.quit
    assert reaction.messages == (
        (STOP_KEY, StopCommand(t=3.5, source="operator", reason="operator stop key")),
    )
    assert core.target is None and core.stops_sent == 1
    # The next move starts from the measured base again, not from the dropped target.
    assert pose_of(sent_target(core, "i")) == pytest.approx((1.0, 2.0 + STEP, YAW))


@pytest.mark.parametrize("token", ["q", "Q", "\x03", "\x04"])
def test_quit_stops_the_robot_and_asks_to_quit(token):
    core = core_with_robot()
    reaction = core.press(token, 2.0)
    assert reaction.quit
    assert reaction.messages == (
        (STOP_KEY, StopCommand(t=2.0, source="operator", reason="operator quit")),
    )


def test_unbound_keys_do_nothing_but_say_so():
    core = core_with_robot()
    for token in ["x", "\t", "é", "\x1a"]:
        reaction = core.press(token, 1.0)
        assert reaction.messages == () and not reaction.quit
        assert "unbound" in core.notice
    assert command_for("?") is Command.HELP


def test_help_toggles_and_is_on_the_screen():
    core = core_with_robot()
    assert not any("turn left (ccw)" in line for line in render(core, 10.0))
    core.press("?", 1.0)
    assert any("turn left (ccw)" in line for line in render(core, 10.0))
    core.press("?", 1.0)
    assert not any("turn left (ccw)" in line for line in render(core, 10.0))


def screen_field(core: OperatorCore, name: str, now: float = 10.0) -> str:
    (line,) = [line for line in render(core, now) if line.startswith(name + " ")]
    return line[len(name) :].strip()


def test_screen_shows_target_measured_pose_mode_step_size_services():
    core = core_with_robot(walking=True, step=12)
    assert screen_field(core, "target") == NO_TARGET_TEXT
    sent_target(core, "i")
    core.on_alive({"navigator", "operator", "robot"})
    assert screen_field(core, "target").startswith("x=+1.000 m  y=+2.100 m  theta=+1.571 rad")
    assert "(+90.0 deg)" in screen_field(core, "target")
    assert screen_field(core, "measured").startswith("x=+1.000 m  y=+2.000 m  theta=+1.571 rad")
    assert "STALE" not in screen_field(core, "measured", now=10.1)
    assert screen_field(core, "mode") == "walking"
    assert screen_field(core, "steps").startswith("12 ")
    assert "targets sent 1" in screen_field(core, "steps")
    assert screen_field(core, "step size").startswith("0.10 m / 0.2 rad")
    assert screen_field(core, "services") == "navigator, operator, robot"
    assert screen_field(core, "last") == "sent target: forward"
    core.on_robot_state(robot_state(x=-99.999, y=-99.999, yaw=-3.1), received_at=0.0)
    assert max(len(line) for line in render(core, now=9.9)) < 80  # stale, far, heading < 0


def test_screen_modes_and_missing_data():
    core = OperatorCore()
    assert screen_field(core, "measured") == "no robot state yet"
    assert screen_field(core, "mode").startswith("unknown")
    assert screen_field(core, "services") == "none seen"
    assert screen_field(core, "steps").startswith("- ")
    core.on_robot_state(robot_state(walking=False), received_at=0.0)
    assert screen_field(core, "mode") == "standing"
    core.on_robot_state(robot_state(fallen=True, walking=True), received_at=0.0)
    assert screen_field(core, "mode") == "FALLEN"
    assert "STALE 2.0 s" in screen_field(core, "measured", now=2.0)


def test_targets_and_stops_from_other_sources_are_followed_but_our_echoes_ignored():
    core = core_with_robot()
    sent_target(core, "i")
    sent_target(core, "i")  # target now (1, 2.2)
    # The echo of the first press arrives late: it must not undo the second.
    core.on_target(Target(t=5.0, x=1.0, y=2.1, theta=YAW, source="operator"))
    assert core.target == Pose2(1.0, 2.0 + 2 * STEP, YAW)
    core.on_target(Target(t=6.0, x=1.5, y=2.5, theta=0.0, source="api"))
    assert core.target == Pose2(1.5, 2.5, 0.0)
    assert pose_of(sent_target(core, "i")) == pytest.approx((1.5 + STEP, 2.5, 0.0))
    # A robot-frame target is relative to the measured base (1, 2, +90 deg).
    core.on_target(Target(t=7.0, x=1.0, y=0.0, theta=0.5, frame="robot", source="api"))
    assert (core.target.x, core.target.y, core.target.theta) == pytest.approx((1.0, 3.0, YAW + 0.5))
    core.on_stop(StopCommand(t=8.0, source="operator"))  # our own echo: no news
    assert core.target is not None
    core.on_stop(StopCommand(t=8.0, source="api", reason="estop"))
    assert core.target is None and core.notice == "stopped by api: estop"


def test_heartbeat_message():
    beat = heartbeat(4, 12.5, "operator")
    assert (beat.seq, beat.t, beat.source) == (4, 12.5, "operator")


# -- key decoding ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("data", "tokens"),
    [
        (b"ijkl", ["i", "j", "k", "l"]),
        (b"\x1b[A\x1b[B\x1b[C\x1b[D", ["UP", "DOWN", "RIGHT", "LEFT"]),
        (b"\x1bOA\x1bOD", ["UP", "LEFT"]),  # application cursor mode
        (b"\x1b[1;2A", ["UP"]),  # shift+up
        (b"\x1b[3~i", ["i"]),  # delete key: dropped
        (b"\x1bi", ["i"]),  # Esc then i (or Alt+i)
        (b" q", [" ", "q"]),
    ],
)
def test_key_decoder(data, tokens):
    decoder = KeyDecoder()
    assert decoder.feed(data) == tokens
    assert not decoder.pending


def test_key_decoder_keeps_a_split_escape_sequence_for_the_next_read():
    decoder = KeyDecoder()
    assert decoder.feed(b"i\x1b") == ["i"]
    assert decoder.pending
    assert decoder.feed(b"[") == []
    assert decoder.pending
    assert decoder.feed(b"Cu") == ["RIGHT", "u"]
    assert not decoder.pending
    # A lone Esc, flushed by the shell when nothing follows it: dropped.
    assert decoder.feed(b"\x1b") == []
    assert decoder.flush() == []
    assert decoder.feed(b"[A") == ["[", "A"]  # no longer part of a sequence


def test_the_target_may_not_run_away_from_the_robot():
    core = core_with_robot(step=0)
    for _ in range(30):
        core.press("+", 1.0)
    assert core.linear_step_m == pytest.approx(0.5)
    for i in range(3):  # 0.5, 1.0, 1.5 m ahead: up to the limit
        assert pose_of(sent_target(core, "i")) == pytest.approx((1.0, 2.5 + 0.5 * i, YAW))
    assert pytest.approx(1.5) == MAX_LEAD_M
    for token in ["i", "UP", "j", "l"]:  # a held key: every further move away is refused
        assert core.press(token, 1.0).messages == ()
        assert "not sent" in core.notice
    assert core.target == Pose2(1.0, 3.5, YAW)
    sent_target(core, "u")  # turning in place is fine
    sent_target(core, "o")
    assert pose_of(sent_target(core, "k")) == pytest.approx((1.0, 3.0, YAW))  # back: closer
    # Once the robot catches up, the target may move on.
    core.on_robot_state(robot_state(y=3.0), received_at=11.0)
    assert pose_of(sent_target(core, "i")) == pytest.approx((1.0, 3.5, YAW))


def test_other_services_warnings_reach_the_status_line():
    core = core_with_robot()
    record = LogRecord(t=1.0, level="info", service="navigator", message="tick")
    core.on_log(record)
    assert core.notice == "ready"
    own = LogRecord(t=1.0, level="warning", service="operator", message="heartbeat not sent")
    core.on_log(own)  # already shown by the shell's own handler
    assert core.notice == "ready"
    refused = LogRecord(t=1.0, level="warning", service="navigator", message="target refused")
    core.on_log(refused)
    assert screen_field(core, "last") == "navigator warning: target refused"
