"""The joystick operator: js_event decoding and mapping (pure), and a FIFO standing in for
/dev/input/js0 end to end over a real zenoh session on loopback."""

import os
import signal
import subprocess
import sys
import threading

import pytest

from operator_cli.joystick.events import (
    AXIS_MAX,
    EVENT,
    JS_EVENT_AXIS,
    JS_EVENT_BUTTON,
    JS_EVENT_INIT,
    EventDecoder,
    JsEvent,
)
from operator_cli.joystick.mapping import JoystickCore, JoystickMapping, axis_fraction
from operator_cli.steering import STEER_REPEAT_PERIOD_S, Stick
from schemas import HEARTBEAT_KEY, STEER_KEY, STOP_KEY, Steer, StopCommand
from tests.test_operator_pty import PATIENCE_S, Inbox, zenoh_side  # noqa: F401 - the fixture


def axis(number: int, value: int, *, initial: bool = False, ms: int = 0) -> JsEvent:
    return JsEvent(ms, value, JS_EVENT_AXIS | (JS_EVENT_INIT if initial else 0), number)


def button(number: int, pressed: bool, *, initial: bool = False) -> JsEvent:
    return JsEvent(0, int(pressed), JS_EVENT_BUTTON | (JS_EVENT_INIT if initial else 0), number)


def initial_state(axes: int = 6, buttons: int = 4) -> list[JsEvent]:
    """What the driver reports on open: every axis and button, flagged JS_EVENT_INIT."""
    return [button(n, False, initial=True) for n in range(buttons)] + [
        axis(n, 0, initial=True) for n in range(axes)
    ]


# -- js_event decoding ------------------------------------------------------------------------


def test_js_event_layout_is_the_kernels():
    assert EVENT.size == 8
    data = EVENT.pack(123456, -32767, JS_EVENT_AXIS | JS_EVENT_INIT, 3)
    (event,) = EventDecoder().feed(data)
    assert event == JsEvent(123456, -32767, JS_EVENT_AXIS | JS_EVENT_INIT, 3)
    assert event.is_axis and event.initial and not event.is_button
    assert event.encode() == data
    assert button(0, True).is_button and not button(0, True).initial


def test_decoder_keeps_a_record_split_between_reads():
    data = b"".join(e.encode() for e in [axis(1, -20000), button(2, True), axis(0, 5)])
    decoder = EventDecoder()
    assert decoder.feed(data[:5]) == []
    assert decoder.pending == 5
    assert decoder.feed(data[5:13]) == [axis(1, -20000)]
    assert decoder.feed(data[13:]) == [button(2, True), axis(0, 5)]
    assert decoder.pending == 0


# -- mapping ---------------------------------------------------------------------------------


def test_dead_zone_then_rescaled_to_full_travel():
    assert axis_fraction(0, 0.1) == 0.0
    assert axis_fraction(int(0.1 * AXIS_MAX), 0.1) == 0.0
    assert axis_fraction(AXIS_MAX, 0.1) == 1.0
    assert axis_fraction(-32768, 0.1) == -1.0  # s16's extra negative value is clamped
    assert axis_fraction(int(0.55 * AXIS_MAX), 0.1) == pytest.approx(0.5, abs=1e-4)
    assert axis_fraction(-int(0.55 * AXIS_MAX), 0.1) == pytest.approx(-0.5, abs=1e-4)


def test_default_mapping_up_is_forward_left_is_left_right_stick_left_turns_ccw():
    core = JoystickCore()
    for event in initial_state():
        core.on_event(event, t=0.0, now=0.0)
    core.on_event(axis(1, -AXIS_MAX), t=0.0, now=0.0)  # left stick up
    core.on_event(axis(0, -AXIS_MAX), t=0.0, now=0.0)  # left stick left
    core.on_event(axis(3, -AXIS_MAX), t=0.0, now=0.0)  # right stick left
    assert core.stick() == Stick(1.0, 1.0, 1.0)
    core.on_event(axis(4, AXIS_MAX), t=0.0, now=0.0)  # an unmapped axis changes nothing
    assert core.stick() == Stick(1.0, 1.0, 1.0)


def test_mapping_is_configurable_and_checked():
    mapping = JoystickMapping(axes={"x": 4, "y": 3, "yaw": 0}, flip=frozenset(), dead_zone=0.0)
    core = JoystickCore(mapping)
    core.on_event(axis(4, AXIS_MAX // 2), t=0.0, now=0.0)
    assert core.stick().x == pytest.approx(0.5, abs=1e-4)
    for bad in [
        {"axes": {"x": 1, "y": 1, "yaw": 3}},
        {"axes": {"x": 1, "y": 0}},
        {"flip": frozenset({"z"})},
        {"dead_zone": 0.95},
        {"stop_button": 300},
    ]:
        with pytest.raises(ValueError):
            JoystickMapping(**bad)


def test_off_centre_streams_steers_centre_sends_one_centred_steer():
    core = JoystickCore(source="joystick")
    for event in initial_state():
        assert core.on_event(event, t=0.0, now=0.0) == []  # centred: nothing to say
    ((key, first),) = core.on_event(axis(1, -AXIS_MAX), t=5.0, now=1.0)
    assert key == STEER_KEY and isinstance(first, Steer)
    assert (first.x, first.y, first.yaw, first.source, first.t) == (1.0, 0.0, 0.0, "joystick", 5.0)
    assert core.tick(t=5.0, now=1.05) == []
    assert core.due_at() == pytest.approx(1.0 + STEER_REPEAT_PERIOD_S)
    ((_, again),) = core.tick(t=5.1, now=1.0 + STEER_REPEAT_PERIOD_S)
    assert again.x == 1.0
    ((_, released),) = core.on_event(axis(1, 1000), t=5.2, now=1.2)  # inside the dead zone
    assert released.centred
    assert core.tick(t=9.0, now=9.0) == [] and core.due_at() is None


def test_the_stick_must_pass_the_centre_before_it_steers():
    core = JoystickCore()
    # Opened with the stick pushed: the driver's initial state is off centre.
    events = [*initial_state()[:-6], axis(0, 0, initial=True), axis(1, -AXIS_MAX, initial=True)]
    assert [m for e in events for m in core.on_event(e, t=0.0, now=0.0)] == []
    assert core.on_event(axis(1, -30000), t=0.0, now=0.1) == []
    core.on_event(axis(1, 0), t=0.0, now=0.2)  # back through the centre: steering is on
    assert core.on_event(axis(1, -30000), t=0.0, now=0.3)[0][0] == STEER_KEY


def test_stop_button_stops_and_latches_until_the_centre():
    core = JoystickCore()
    for event in initial_state():
        core.on_event(event, t=0.0, now=0.0)
    core.on_event(axis(1, -AXIS_MAX), t=0.0, now=0.0)
    ((key, stop), (then, centred)) = core.on_event(button(0, True), t=2.0, now=0.5)
    assert key == STOP_KEY and isinstance(stop, StopCommand)
    assert then == STEER_KEY and centred.centred
    assert (stop.reason, stop.source, stop.t) == ("joystick stop button", "joystick", 2.0)
    assert core.on_event(button(0, False), t=2.0, now=0.6) == []  # the release is nothing
    assert core.on_event(axis(1, -AXIS_MAX + 5), t=2.0, now=0.7) == []  # still held: no walk
    assert core.tick(t=2.0, now=5.0) == []
    assert core.on_event(button(1, True), t=2.0, now=5.0) == []  # another button: nothing
    core.on_event(axis(1, 0), t=2.0, now=5.1)
    assert core.on_event(axis(1, -AXIS_MAX), t=2.0, now=5.2)[0][0] == STEER_KEY


# -- a FIFO for a device, real zenoh --------------------------------------------------------


def start_joystick_operator(endpoint: str, device: str, *extra: str) -> subprocess.Popen:
    env = dict(os.environ)
    env.pop("ZENOH_CONFIG", None)
    command = [sys.executable, "-m", "operator_cli.keyboard", "--joystick", device]
    command += ["--mode", "client", "--connect", endpoint, "--no-multicast-scouting", *extra]
    return subprocess.Popen(
        command,
        stdin=subprocess.DEVNULL,  # no terminal needed
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        env=env,
        text=True,
    )


class Pad:
    """The writing end of the FIFO: the test's joystick."""

    def __init__(self, path: str) -> None:
        self.fd = os.open(path, os.O_WRONLY)  # blocks until the operator opens it to read

    def send(self, *events: JsEvent) -> None:
        os.write(self.fd, b"".join(event.encode() for event in events))

    def unplug(self) -> None:
        os.close(self.fd)


def test_a_fifo_joystick_streams_steers_stops_on_release_and_button_and_exits_on_eof(
    zenoh_side,  # noqa: F811 - the fixture
    tmp_path,
):
    bus, endpoint = zenoh_side
    steer, stops, beats = Inbox(), Inbox(), Inbox()
    bus.subscribe(STEER_KEY, steer)
    bus.subscribe(STOP_KEY, stops)
    bus.subscribe(HEARTBEAT_KEY, beats)
    device = str(tmp_path / "js0")
    os.mkfifo(device)
    process = start_joystick_operator(endpoint, device, "--dead-zone", "0.2")
    output: list[str] = []
    reader = threading.Thread(target=lambda: output.extend(process.stdout), daemon=True)
    reader.start()
    try:
        pad = Pad(device)
        assert bus.wait_for_services(["operator"], PATIENCE_S), output
        beats.wait_for(lambda items: len(items) >= 2)  # the dead-man heartbeat runs

        pad.send(*initial_state(), axis(1, -AXIS_MAX // 2))  # half forward
        got = steer.wait_for(lambda items: len(items) >= 3)  # repeated while held
        pad.send(axis(1, 0))  # released
        got = steer.wait_for(lambda items: items[-1].centred)
        half = (0.5 - 0.2) / (1 - 0.2)  # the dead zone rescaled away
        assert {(round(m.x, 3), m.y, m.yaw) for m in got[:-1]} == {(round(half, 3), 0.0, 0.0)}
        assert all(m.source == "joystick" for m in got)

        pad.send(axis(0, AXIS_MAX))  # right: -y
        steer.wait_for(lambda items: items[-1].y == -1.0)
        pad.send(button(0, True))
        (stop,) = stops.wait_for(lambda items: len(items) >= 1)
        assert stop.reason == "joystick stop button"

        pad.unplug()  # EOF: the device is gone
        assert process.wait(PATIENCE_S) == 0
        reasons = [m.reason for m in stops.wait_for(lambda items: len(items) >= 2)]
        assert reasons == ["joystick stop button", "joystick closed"]
        assert bus.wait_for_services_gone(["operator"], PATIENCE_S)
    finally:
        if process.poll() is None:
            process.kill()
        process.wait()
        reader.join(PATIENCE_S)
    assert "Traceback" not in "".join(output), output


def test_sigterm_stops_and_a_bad_device_or_mapping_is_a_clear_error(zenoh_side, tmp_path):  # noqa: F811
    bus, endpoint = zenoh_side
    stops = Inbox()
    bus.subscribe(STOP_KEY, stops)
    device = str(tmp_path / "js0")
    os.mkfifo(device)
    process = start_joystick_operator(endpoint, device)
    try:
        pad = Pad(device)
        assert bus.wait_for_services(["operator"], PATIENCE_S)
        process.send_signal(signal.SIGTERM)
        assert process.wait(PATIENCE_S) == 128 + signal.SIGTERM
        (stop,) = stops.wait_for(lambda items: len(items) >= 1)
        assert stop.reason == "quit on SIGTERM"
        pad.unplug()
    finally:
        if process.poll() is None:
            process.kill()
        process.wait()
    missing = start_joystick_operator(endpoint, str(tmp_path / "nothing"), "-q")
    out, _ = missing.communicate(timeout=PATIENCE_S)
    assert missing.returncode == 2 and "cannot open" in out and "No such file" in out
    assert "opening" not in out  # -q: errors only, no progress
    same = start_joystick_operator(endpoint, device, "--axis-x", "0", "--axis-y", "0")
    out, _ = same.communicate(timeout=PATIENCE_S)
    assert same.returncode == 2 and "distinct" in out
