"""The control link's codec and its two ends on a real unix socket (in one process, threads).

The codec: every frame round-trips exactly into the same pydantic models; truncated,
other-version, unknown-kind and non-finite frames are refused with FrameError. The ends:
only a peer holding the pattern generator's credential gets to drive; a bad frame from it is
logged (rate-limited) and dropped, never taken; the directory and socket are private, and a
process of another uid cannot even reach the socket.
"""

from __future__ import annotations

import logging
import math
import os
import socket
import stat
import struct
import threading
import time
from pathlib import Path

import pytest

from robot_sim import model
from schemas import Contacts, JointCommand, RobotState
from schemas import control_link as wire
from services.common.control_link import (
    AnswerPipeline,
    ControlLinkError,
    LinkClient,
    LinkServer,
    link_path,
)
from services.robot.options import add_arguments as robot_arguments

CREDENTIAL = b"s3cret-of-the-pattern-generator"


def state(t: float = 1.25, **changes) -> RobotState:
    fields = dict(
        t=t,
        base=(0.1, -0.2, 0.7, 0.01, -0.02, 3.0),
        left_foot=(0.0, 0.1, 0.0, 0.1),
        right_foot=(0.0, -0.1, 0.01, -3.1),
        contacts=Contacts(left=True, right=False),
        cop=(0.01, 0.02),
        fallen=False,
        step=3,
        walking=True,
        holding=False,
    )
    return RobotState(**{**fields, **changes})


def command(t: float = 1.25, seq: int = 7) -> JointCommand:
    positions = tuple(0.1 * k - 0.5 for k in range(model.NUM_JOINTS))
    return JointCommand(t=t, positions=positions, seq=seq, step=2, walking=True)


# --- codec ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "original",
    [
        state(),
        state(cop=None, fallen=True, walking=False, holding=True, step=0),
        state(contacts=Contacts(left=False, right=True), t=0.0),
    ],
)
def test_a_state_round_trips_exactly(original):
    assert wire.decode_state(wire.encode_state(original)) == original


def test_a_command_and_an_idle_frame_round_trip_exactly():
    original = command()
    assert wire.decode_command(wire.encode_command(original)) == original
    assert wire.decode_idle(wire.encode_idle(2.5)) == 2.5
    nonce = bytes(range(32))
    assert wire.decode_challenge(wire.encode_challenge(nonce, True)) == (nonce, True)
    hello = wire.encode_hello("pattern-generator", nonce, bytes(32))
    assert wire.decode_hello(hello) == ("pattern-generator", nonce, bytes(32))
    assert wire.decode_refused(wire.encode_refused("no")) == "no"


def _nan_state_frame() -> bytes:
    frame = bytearray(wire.encode_state(state()))
    struct.pack_into("<d", frame, 2 + 8, math.nan)  # base x
    return bytes(frame)


def _negative_time_state_frame() -> bytes:
    frame = bytearray(wire.encode_state(state()))
    struct.pack_into("<d", frame, 2, -1.0)
    return bytes(frame)


def _inf_command_frame() -> bytes:
    frame = bytearray(wire.encode_command(command()))
    struct.pack_into("<d", frame, 2 + 8 * 3, math.inf)  # a position
    return bytes(frame)


@pytest.mark.parametrize(
    ("frame", "why"),
    [
        (b"", "truncated"),
        (b"\x01", "truncated"),
        (wire.encode_state(state())[:-1], "bytes, expected"),
        (wire.encode_state(state()) + b"\0", "bytes, expected"),
        (bytes([wire.VERSION - 1]) + wire.encode_state(state())[1:], "version 1"),
        (bytes([wire.VERSION, 0x63]) + wire.encode_state(state())[2:], "unknown kind"),
        (wire.encode_command(command()), "expected a state frame"),
        (_nan_state_frame(), "non-finite"),
        (wire.encode_state(state())[:-1] + b"\x80", "unknown flags"),
        (_negative_time_state_frame(), "state frame refused"),
    ],
)
def test_bad_state_frames_are_refused(frame, why):
    with pytest.raises(wire.FrameError, match=why):
        wire.decode_state(frame)


def test_the_welcome_carries_the_command_lag_within_its_bounds():
    mac = bytes(range(wire.MAC_BYTES))
    for lag in range(wire.MAX_COMMAND_LAG_TICKS + 1):
        assert wire.decode_welcome(wire.encode_welcome(lag, mac)) == (lag, mac)
    with pytest.raises(ValueError, match="command lag"):
        wire.encode_welcome(wire.MAX_COMMAND_LAG_TICKS + 1, mac)
    too_far = bytearray(wire.encode_welcome(0, mac))
    too_far[2] = wire.MAX_COMMAND_LAG_TICKS + 1
    with pytest.raises(wire.FrameError, match="command lag"):
        wire.decode_welcome(bytes(too_far))
    # the lag is under the mac: a welcome whose lag was changed does not verify
    assert wire.welcome_context(0) != wire.welcome_context(1)


def test_bad_command_frames_are_refused():
    with pytest.raises(wire.FrameError, match="non-finite"):
        wire.decode_command(_inf_command_frame())
    negative_t = bytearray(wire.encode_command(command()))
    struct.pack_into("<d", negative_t, 2, -0.5)
    with pytest.raises(wire.FrameError, match="command frame refused"):
        wire.decode_command(bytes(negative_t))
    with pytest.raises(wire.FrameError, match="bytes, expected"):  # a position short
        wire.decode_command(wire.encode_command(command())[:-8])
    with pytest.raises(wire.FrameError, match="bad time"):
        wire.decode_idle(wire.encode_idle(math.nan))


def test_the_default_path_is_per_bus_and_off_is_none(tmp_path):
    import argparse

    parser = argparse.ArgumentParser()
    robot_arguments(parser)
    parse = parser.parse_args
    state_dir = ["--state-dir", str(tmp_path)]
    a = link_path(parse([*state_dir, "--connect", "tcp/127.0.0.1:7447"]))
    b = link_path(parse([*state_dir, "--connect", "tcp/127.0.0.1:7448"]))
    assert a != b and a.parent == b.parent == tmp_path / wire.SOCKET_SUBDIR
    assert link_path(parse([*state_dir, "--control-link", "off"])) is None
    assert link_path(parse(["--control-link", str(tmp_path / "x.sock")])) == tmp_path / "x.sock"


# --- the two ends ---------------------------------------------------------------------------


@pytest.fixture
def socket_path(tmp_path) -> Path:
    return tmp_path / "state" / wire.SOCKET_SUBDIR / "bus.sock"


def connect_until_up(client: LinkClient, patience_s: float = 10.0) -> bool:
    deadline = time.monotonic() + patience_s
    while time.monotonic() < deadline:
        if client.connect():
            return True
        time.sleep(0.05)
    return False


def refusal(client: LinkClient) -> str:
    """Why ``client``'s one connection attempt failed (it must fail)."""
    client._next_try = 0.0
    assert not client.connect()
    return client._last_failure or ""


def test_the_socket_is_private_and_a_stale_one_is_replaced(socket_path):
    socket_path.parent.mkdir(parents=True, mode=0o700)
    stale = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    stale.bind(os.fspath(socket_path))
    stale.close()  # bound, never listened: what a robot killed with -9 leaves
    with LinkServer(socket_path, CREDENTIAL):
        assert stat.S_IMODE(socket_path.parent.stat().st_mode) == 0o700
        assert stat.S_IMODE(socket_path.stat().st_mode) == 0o600
        with pytest.raises(ControlLinkError, match="another robot listens"):
            LinkServer(socket_path, CREDENTIAL).start()
    assert not socket_path.exists()


def test_a_directory_open_to_others_is_refused(socket_path):
    socket_path.parent.mkdir(parents=True)
    socket_path.parent.chmod(0o755)
    with pytest.raises(ControlLinkError, match="open to others"):
        LinkServer(socket_path, None).start()
    with pytest.raises(ControlLinkError, match="not private"):
        LinkClient(socket_path, None)._handshake()


def test_states_and_commands_cross_and_the_lockstep_wait_returns_on_the_answer(socket_path):
    with LinkServer(socket_path, CREDENTIAL) as server:
        client = LinkClient(socket_path, CREDENTIAL)
        assert connect_until_up(client)
        assert server.send_state(state(t=0.5))
        assert not server.wait_for_answer(0.05)  # nobody answered yet
        client.wait(5.0)
        assert client.receive_states() == [state(t=0.5)]
        assert client.send_command(command(t=0.5))
        assert server.wait_for_answer(5.0)
        assert server.take() == command(t=0.5)
        assert server.send_state(state(t=0.505))
        client.wait(5.0)
        assert client.receive_states() == [state(t=0.505)]
        assert client.send_idle(0.505)
        assert server.wait_for_answer(5.0)
        assert server.take() is None  # an idle frame is no command
        assert (server.pipeline.expected, server.pipeline.on_time) == (2, 2)
        # only the first wait had to wait (and timed out): the answers came before the others
        assert server.pipeline.late_waits == 1 and server.pipeline.superseded == 0
        client.close()
        assert wait(lambda: (server.take(), not server.connected)[1])
        assert not server.send_state(state(t=0.51))


def test_only_the_holder_of_the_credential_drives_and_one_at_a_time(socket_path, caplog):
    caplog.set_level(logging.WARNING, "railstep.control_link")
    with LinkServer(socket_path, CREDENTIAL) as server:
        assert "wrong credential" in refusal(LinkClient(socket_path, b"guessed"))
        assert "has none" in refusal(LinkClient(socket_path, None))
        # a raw client that skips the handshake and sends a command right away
        raw = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        raw.connect(os.fspath(socket_path))
        raw.send(wire.encode_command(command()))
        raw.settimeout(5.0)
        assert wire.frame_kind(raw.recv(wire.MAX_FRAME)) == wire.CHALLENGE
        assert raw.recv(wire.MAX_FRAME) == b""  # closed on it
        raw.close()
        assert server.take() is None and not server.connected and server.refused == 3
        driver = LinkClient(socket_path, CREDENTIAL)
        assert connect_until_up(driver)
        assert wait(lambda: (server.take(), server.live())[1])
        assert "already driven" in refusal(LinkClient(socket_path, CREDENTIAL))
        assert server.refused == 4
        driver.close()
    refusals = [r.getMessage() for r in caplog.records if "refused a peer" in r.getMessage()]
    assert len(refusals) == 4, refusals


def test_a_robot_without_the_credential_is_not_driven(socket_path):
    """The pattern generator checks the robot too: an end that cannot prove the credential
    (here: one with another) gets no commands."""
    with LinkServer(socket_path, b"another credential"):
        assert "wrong credential" in refusal(LinkClient(socket_path, CREDENTIAL))


def test_insecure_needs_no_credential_but_keeps_the_permissions(socket_path):
    with LinkServer(socket_path, None) as server:
        client = LinkClient(socket_path, None)
        assert connect_until_up(client)
        assert wait(lambda: (server.take(), server.connected)[1])
        client.close()
        assert stat.S_IMODE(socket_path.parent.stat().st_mode) == 0o700


@pytest.mark.skipif(os.geteuid() != 0, reason="switching to another uid needs root")
def test_a_process_of_another_user_cannot_reach_the_socket(socket_path):
    with LinkServer(socket_path, None) as server:
        child = os.fork()
        if child == 0:  # nobody, trying the socket: 3 when refused by the filesystem
            code = 1
            try:
                os.setgid(65534)
                os.setuid(65534)
                probe = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
                probe.connect(os.fspath(socket_path))
                code = 0
            except PermissionError:
                code = 3
            finally:
                os._exit(code)
        _, status = os.waitpid(child, 0)
        assert os.waitstatus_to_exitcode(status) == 3  # the 0700 directory stops it
        assert server.refused == 0 and not server.connected


def test_bad_frames_from_the_driver_are_dropped_with_one_log_line(socket_path, caplog):
    caplog.set_level(logging.WARNING, "railstep.control_link")
    with LinkServer(socket_path, None) as server:
        client = LinkClient(socket_path, None)
        assert connect_until_up(client)
        assert wait(lambda: (server.take(), server.connected)[1])
        assert server.send_state(state(t=2.0))
        for frame in (_inf_command_frame(), b"\x09\x06", wire.encode_state(state()), b"\x01"):
            client._send(frame)
        client.send_command(command(t=2.0, seq=9))
        assert server.wait_for_answer(5.0)
        assert server.take() == command(t=2.0, seq=9)  # the good one, and only it
        assert server.rejections.rejected == 4 and server.connected
        client.close()
    lines = [r for r in caplog.records if "dropped message on control link" in r.getMessage()]
    assert len(lines) == 1, [r.getMessage() for r in lines]


def wait(condition, patience_s: float = 10.0) -> bool:
    deadline = time.monotonic() + patience_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.02)
    return False


def test_a_client_thread_answers_a_lockstep_loop(socket_path):
    """A thousand ticks of send-state / wait-for-answer, the answers from another thread."""
    with LinkServer(socket_path, CREDENTIAL) as server:
        client = LinkClient(socket_path, CREDENTIAL)
        assert connect_until_up(client)
        done = threading.Event()

        def answer() -> None:
            while not done.is_set():
                client.wait(0.05)
                for s in client.receive_states():
                    client.send_command(command(t=s.t, seq=round(s.t * 200)))

        thread = threading.Thread(target=answer, daemon=True)
        thread.start()
        assert wait(lambda: (server.take(), server.connected)[1])
        answered = []
        for k in range(1000):
            server.send_state(state(t=k * 0.005))
            answered.append(server.wait_for_answer(5.0))
            taken = server.take()
            assert taken is not None and taken.seq == k
        done.set()
        thread.join()
        assert all(answered)


@pytest.mark.parametrize("lag", [1, 2])
def test_with_a_lag_each_tick_takes_exactly_the_answer_to_the_state_lag_ticks_back(
    socket_path, lag
):
    """A thousand ticks at `lag`: the client thread answers every state in order; each tick
    executes the answer to the state `lag` sends back, never an older or newer one."""
    with LinkServer(socket_path, None, lag=lag) as server:
        client = LinkClient(socket_path, None)
        assert connect_until_up(client)
        assert client.lag == lag  # the welcome says it: the pattern generator answers ahead
        done = threading.Event()

        def answer() -> None:
            while not done.is_set():
                client.wait(0.05)
                for s in client.receive_states():
                    client.send_command(command(t=s.t, seq=round(s.t * 200)))

        thread = threading.Thread(target=answer, daemon=True)
        thread.start()
        assert wait(lambda: (server.take(), server.connected)[1])
        taken = []
        for k in range(1000):
            command_taken = server.take()
            taken.append(None if command_taken is None else command_taken.seq)
            server.send_state(state(t=k * 0.005))
            assert server.wait_for_answer(5.0)
        done.set()
        thread.join()
    assert taken == [None] * (lag + 1) + list(range(1000 - lag - 1))
    pipeline = server.pipeline
    assert pipeline.expected == pipeline.on_time == 1000 - lag - 1
    assert pipeline.missed == pipeline.late == pipeline.superseded == 0


# --- the pipeline alone ---------------------------------------------------------------------


def test_the_pipeline_takes_the_due_answer_counts_a_miss_and_drops_its_late_answer():
    pipeline = AnswerPipeline(lag=1)
    assert pipeline.take() is None and pipeline.expected == 0  # nothing due yet
    pipeline.sent(0.0)
    assert pipeline.take() is None and pipeline.expected == 0  # one state: due after two
    pipeline.sent(0.005)
    pipeline.arrived(0.005, command(t=0.005, seq=1))  # newer than due: kept for its tick
    assert pipeline.answered()  # a later state's answer: the due one will not come first
    assert pipeline.take() is None and pipeline.missed == 1  # the answer to 0.0 never came
    pipeline.arrived(0.0, command(t=0.0, seq=0))  # it comes late: dropped, never executed
    assert pipeline.late == 1
    pipeline.sent(0.010)
    assert pipeline.take() == command(t=0.005, seq=1)
    pipeline.sent(0.015)
    pipeline.arrived(0.010, None)  # idle: answered, no command
    assert pipeline.answered() and pipeline.take() is None
    assert (pipeline.expected, pipeline.on_time, pipeline.missed) == (3, 2, 1)
    assert pipeline.superseded == 0
    assert "2/3 ticks (66.67%)" in pipeline.summary()


def test_the_pipeline_counts_an_answer_passed_over_as_superseded_and_refuses_a_negative_lag():
    pipeline = AnswerPipeline(lag=0)
    pipeline.sent(1.0)
    pipeline.arrived(0.5, command(t=0.5))  # answers a state this pipeline never had due
    pipeline.arrived(1.0, command(t=1.0))
    assert pipeline.take() == command(t=1.0)
    assert pipeline.superseded == 1 and pipeline.on_time == 1
    pipeline.reset()
    assert pipeline.due_t is None and pipeline.take() is None
    with pytest.raises(ValueError, match="lag"):
        AnswerPipeline(lag=-1)
