"""Hold-to-walk keys and the Steer stream's pacing: pure, every time passed in (no sleeps)."""

import math

import pytest

from operator_cli.keyboard.hold import (
    DEFAULT_KEY_TIMEOUT_S,
    HOLD_MOVES,
    MAX_KEY_TIMEOUT_S,
    HoldCore,
    stick_for,
)
from operator_cli.keyboard.screen import render
from operator_cli.steering import (
    CENTRE,
    MIN_STEER_INTERVAL_S,
    STEER_REPEAT_PERIOD_S,
    SteerStream,
    Stick,
)
from schemas import STEER_KEY, STEER_TIMEOUT_S, STOP_KEY, Steer, StopCommand, decode, encode


def steers(reaction) -> list[Steer]:
    return [m for key, m in reaction.messages if key == STEER_KEY]


def stops(reaction) -> list[StopCommand]:
    return [m for key, m in reaction.messages if key == STOP_KEY]


# -- the layout ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("key", "stick"),
    [
        ("i", (1, 0, 0)),
        (",", (-1, 0, 0)),
        ("j", (0, 0, 1)),  # turn left = counter-clockwise = +yaw
        ("l", (0, 0, -1)),
        ("u", (1, 0, 1)),
        ("o", (1, 0, -1)),
        ("m", (-1, 0, -1)),
        (".", (-1, 0, 1)),
        ("J", (0, 1, 0)),  # shift: sideways, left = +y
        ("L", (0, -1, 0)),
        ("U", (1, 1, 0)),
        ("O", (1, -1, 0)),
        ("M", (-1, 1, 0)),
        ("<", (-1, 0, 0)),
        (">", (-1, -1, 0)),
        ("UP", (1, 0, 0)),
    ],
)
def test_teleop_twist_keyboard_layout_in_the_body_frame(key, stick):
    assert stick_for(key, 1.0) == Stick(*stick)
    assert stick_for(key, 0.5) == Stick(*stick).scaled(0.5)


def test_k_space_and_unbound_keys_are_not_moves():
    for key in ("k", "K", " ", "x", "h", "\x1b"):
        assert stick_for(key, 1.0) is None
    assert len(HOLD_MOVES) == 20


# -- a held key -----------------------------------------------------------------------------


def test_a_held_key_walks_while_its_repeats_arrive_and_is_released_after_the_timeout():
    core = HoldCore(speed=0.5)
    first = steers(core.press("i", t=100.0, now=10.0))
    assert [(s.x, s.y, s.yaw, s.source, s.t) for s in first] == [(0.5, 0.0, 0.0, "operator", 100.0)]
    # Repeats every 33 ms for a second: the same stick, re-sent every STEER_REPEAT_PERIOD_S.
    sent = list(first)
    now = 10.0
    for _ in range(30):
        now += 0.033
        sent += steers(core.press("i", t=100.0, now=now))
        sent += steers(core.tick(t=100.0, now=now))
    assert all((s.x, s.y, s.yaw) == (0.5, 0.0, 0.0) for s in sent)
    assert 1.0 / STEER_REPEAT_PERIOD_S - 2 <= len(sent) <= 1.0 / STEER_REPEAT_PERIOD_S + 2
    last_repeat = now
    # Still held just before the timeout; released at it: one centred Steer, then silence.
    assert core.due_at() is not None
    before = core.tick(t=101.0, now=last_repeat + DEFAULT_KEY_TIMEOUT_S - 1e-3)
    assert all(not s.centred for s in steers(before)) and core.held == "i"
    released = steers(core.tick(t=101.0, now=last_repeat + DEFAULT_KEY_TIMEOUT_S))
    assert [s.centred for s in released] == [True]
    assert core.held is None and core.stick == CENTRE
    assert steers(core.tick(t=102.0, now=last_repeat + 5.0)) == []
    assert core.due_at() is None
    assert DEFAULT_KEY_TIMEOUT_S <= MAX_KEY_TIMEOUT_S <= 0.6


def test_without_repeats_a_held_stick_is_still_resent_until_released():
    """Between a press and its first repeat (a terminal's repeat delay) the navigator must
    not time the stick out: it is re-sent every STEER_REPEAT_PERIOD_S < STEER_TIMEOUT_S."""
    core = HoldCore(key_timeout_s=0.5)
    assert steers(core.press("J", t=0.0, now=0.0))[0].y == 0.5
    times = []
    now = 0.0
    while core.held is not None:
        now = core.due_at()
        if steers(core.tick(t=now, now=now)) and core.held is not None:
            times.append(now)
    assert now == pytest.approx(0.5)
    gaps = [b - a for a, b in zip([0.0, *times], [*times, now], strict=True)]
    assert max(gaps) <= STEER_REPEAT_PERIOD_S + 1e-9 < STEER_TIMEOUT_S


def test_changing_keys_sends_the_new_stick_at_once_within_the_rate_bound():
    core = HoldCore(speed=1.0)
    core.press("i", t=0.0, now=0.0)
    assert steers(core.press("u", t=0.0, now=0.005)) == []  # 5 ms later: over 50 Hz
    assert core.due_at() == pytest.approx(MIN_STEER_INTERVAL_S)
    (turned,) = steers(core.tick(t=0.0, now=MIN_STEER_INTERVAL_S))
    assert (turned.x, turned.yaw) == (1.0, 1.0)


def test_k_space_and_any_unbound_key_stop_at_once():
    for key, reason in [
        ("k", "operator stop key"),
        (" ", "operator stop key"),
        ("x", "operator key 'x'"),
    ]:
        core = HoldCore()
        core.press("i", t=0.0, now=0.0)
        reaction = core.press(key, t=1.0, now=0.1)
        (stop,) = stops(reaction)
        assert (stop.source, stop.reason, stop.t) == ("operator", reason, 1.0)
        # Then a centred stick (the navigator holds off a stick held through a stop until it
        # is released), in that order; nothing more is due.
        assert [key for key, _ in reaction.messages] == [STOP_KEY, STEER_KEY]
        assert [s.centred for s in steers(reaction)] == [True]
        assert core.held is None
        assert core.due_at() is None and core.tick(t=2.0, now=5.0).messages == ()
        assert core.stops_sent == 1


def test_speed_keys_scale_the_held_stick_within_bounds():
    core = HoldCore(speed=0.5)
    core.press("i", t=0.0, now=0.0)
    (faster,) = steers(core.press("+", t=0.0, now=0.2))
    assert faster.x == pytest.approx(0.6)
    for _ in range(10):
        core.press("+", t=0.0, now=0.3)
    assert core.speed == 1.0 and "limit" in core.notice
    for _ in range(20):
        core.press("-", t=0.0, now=0.3)
    assert core.speed == pytest.approx(0.1)
    with pytest.raises(ValueError, match="speed"):
        HoldCore(speed=1.5)
    with pytest.raises(ValueError, match="key timeout"):
        HoldCore(key_timeout_s=0.7)


@pytest.mark.parametrize("key", ["q", "\x03", "\x04"])
def test_quit_keys_stop_and_quit(key):
    core = HoldCore()
    core.press("i", t=0.0, now=0.0)
    reaction = core.press(key, t=1.0, now=0.1)
    assert reaction.quit and [s.reason for s in stops(reaction)] == ["operator quit"]


def test_the_messages_survive_the_wire_and_the_screen_shows_the_stick():
    core = HoldCore(speed=0.5)
    (steer,) = steers(core.press("o", t=3.0, now=0.0))
    assert decode(STEER_KEY, encode(steer)) == steer
    lines = render(core, 0.0)
    (stick_line,) = [line for line in lines if line.startswith("stick ")]
    assert "x=+0.50  y=+0.00  yaw=-0.50" in stick_line and "'o' held" in stick_line
    assert any(line.startswith("speed      0.5") for line in lines)
    assert max(len(line) for line in lines) < 80
    core.press("?", t=3.0, now=0.0)
    assert any("teleop_twist_keyboard" in line for line in render(core, 0.0))


# -- the stream itself ----------------------------------------------------------------------


def test_stream_sends_nothing_for_a_centred_stick_and_one_centred_steer_on_release():
    stream = SteerStream()
    assert stream.poll(0.0) is None and stream.due_at() is None
    stream.want(Stick(0.3))
    assert stream.poll(0.0) == Stick(0.3)
    assert stream.poll(0.05) is None
    assert stream.poll(STEER_REPEAT_PERIOD_S) == Stick(0.3)
    stream.want(CENTRE)
    assert stream.poll(STEER_REPEAT_PERIOD_S + 0.001) == CENTRE  # at once, rate bound or not
    assert stream.poll(10.0) is None


def test_stick_is_clamped_and_refuses_nan():
    assert Stick(2.0, -3.0, 0.5) == Stick(1.0, -1.0, 0.5)
    assert Stick(-0.0).centred and Stick(-0.0) == CENTRE
    with pytest.raises(ValueError, match="finite"):
        Stick(math.nan)
