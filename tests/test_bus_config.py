"""Zenoh configuration from flags and $ZENOH_CONFIG, and clean process exit."""

import argparse
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from services.common.errors import ZenohConfigError
from services.common.zenoh_config import (
    CONNECT_RETRY,
    MAX_MESSAGE_BYTES,
    add_zenoh_arguments,
    build_zenoh_config,
    parse_cfg_flag,
    zenoh_config_from_args,
)

REPO = Path(__file__).resolve().parents[1]


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_zenoh_arguments(parser)
    return parser.parse_args(argv)


def get(config, key):
    return json.loads(config.get_json(key))


def test_flags_reach_the_zenoh_config(monkeypatch):
    monkeypatch.delenv("ZENOH_CONFIG", raising=False)
    args = parse(
        "--mode",
        "client",
        "--connect",
        "tcp/127.0.0.1:7447",
        "tcp/127.0.0.1:7448",
        "--connect",
        "tcp/127.0.0.1:7449",
        "--no-multicast-scouting",
        "--cfg",
        "transport/shared_memory/enabled:false",
        "--cfg",
        "scouting/gossip/enabled:false",
    )
    config = zenoh_config_from_args(args)
    assert get(config, "mode") == "client"
    assert get(config, "connect/endpoints") == [f"tcp/127.0.0.1:{p}" for p in (7447, 7448, 7449)]
    assert get(config, "connect/timeout_ms") == -1  # wait for the router, forever
    assert get(config, "connect/exit_on_failure") is False
    assert get(config, "connect/retry") == CONNECT_RETRY
    assert get(config, "scouting/multicast/enabled") is False
    assert get(config, "transport/shared_memory/enabled") is False
    assert get(config, "scouting/gossip/enabled") is False


def test_defaults_are_a_client_of_the_loopback_router_without_scouting(monkeypatch):
    """A standalone service neither listens nor scouts: it joins `railstep up`'s router."""
    monkeypatch.delenv("ZENOH_CONFIG", raising=False)
    config = zenoh_config_from_args(parse())
    assert get(config, "mode") == "client"
    assert get(config, "connect/endpoints") == ["tcp/127.0.0.1:7447"]
    assert not get(config, "listen/endpoints").get("client")  # per mode; a client's: none
    assert get(config, "scouting/multicast/enabled") is False
    [size_filter] = get(config, "low_pass_filter")
    assert size_filter["size_limit"] == MAX_MESSAGE_BYTES and size_filter["key_exprs"] == ["**"]
    peer = zenoh_config_from_args(parse("--mode", "peer", "--multicast-scouting"))
    assert get(peer, "mode") == "peer" and get(peer, "connect/endpoints") == []
    assert get(peer, "scouting/multicast/enabled") in (None, True)


def test_a_service_presents_its_users_password_from_the_state_dir(tmp_path, monkeypatch):
    monkeypatch.delenv("ZENOH_CONFIG", raising=False)
    (tmp_path / "zenoh").mkdir()
    (tmp_path / "zenoh" / "credentials.txt").write_text("api:secret-a\nrobot:secret-r\n")

    def parse_as(user: str, *argv: str) -> argparse.Namespace:
        parser = argparse.ArgumentParser()
        add_zenoh_arguments(parser, user=user)
        return parser.parse_args(argv)

    config = zenoh_config_from_args(parse_as("robot", "--state-dir", str(tmp_path)))
    assert get(config, "transport/auth/usrpwd/user") == "robot"
    assert get(config, "transport/auth/usrpwd/password") == "secret-r"
    monkeypatch.setenv("RAILSTEP_STATE_DIR", str(tmp_path))  # the same, found by env
    config = zenoh_config_from_args(parse_as("api"))
    assert get(config, "transport/auth/usrpwd/password") == "secret-a"
    for unknown in (parse_as("api", "--insecure"), parse_as("viewer"), parse()):
        assert get(zenoh_config_from_args(unknown), "transport/auth/usrpwd/user") is None


def test_zenoh_config_file_is_the_base(tmp_path, monkeypatch):
    path = tmp_path / "zenoh.json5"
    path.write_text('{ mode: "client", connect: { endpoints: ["tcp/127.0.0.1:7000"] } }')
    monkeypatch.setenv("ZENOH_CONFIG", str(path))
    config = zenoh_config_from_args(parse("--listen", "tcp/127.0.0.1:7001"))
    assert get(config, "mode") == "client"  # from the file, not the peer default
    assert get(config, "connect/endpoints") == ["tcp/127.0.0.1:7000"]
    assert get(config, "listen/endpoints") == ["tcp/127.0.0.1:7001"]


def test_bad_config_file_is_a_config_error(tmp_path, monkeypatch):
    path = tmp_path / "zenoh.json5"
    path.write_text("{ mode: ")
    monkeypatch.setenv("ZENOH_CONFIG", str(path))
    with pytest.raises(ZenohConfigError, match="ZENOH_CONFIG"):
        zenoh_config_from_args(parse())


@pytest.mark.parametrize("flag", ["nocolon", ":value", "key:", ""])
def test_cfg_flag_needs_key_and_value(flag):
    with pytest.raises(ZenohConfigError):
        parse_cfg_flag(flag)


def test_cfg_value_may_contain_colons():
    assert parse_cfg_flag('connect/endpoints:["tcp/1.2.3.4:7447"]') == (
        "connect/endpoints",
        '["tcp/1.2.3.4:7447"]',
    )


def test_refused_values_are_config_errors():
    with pytest.raises(ZenohConfigError):
        build_zenoh_config(mode="satellite")
    with pytest.raises(ZenohConfigError, match="nonsense"):
        build_zenoh_config(cfg=["nonsense/key:1"])


def test_process_with_open_bus_exits(tmp_path):
    """A service that forgets close() still exits: the atexit hook closes its session."""
    script = textwrap.dedent(
        """
        from services.common.bus import ZenohBus
        from services.common.zenoh_config import build_zenoh_config
        bus = ZenohBus(build_zenoh_config(mode="peer", multicast_scouting=False,
                                          listen=["tcp/127.0.0.1:0"]))
        bus.subscribe("railstep/**", lambda key, message: None)
        bus.declare_liveliness("forgetful")
        print("opened", flush=True)
        """
    )
    done = subprocess.run(
        [sys.executable, "-c", script], cwd=REPO, capture_output=True, text=True, timeout=30
    )
    assert done.returncode == 0, done.stderr
    assert "opened" in done.stdout


def test_ctrl_c_interrupts_a_client_waiting_for_its_router():
    import signal
    import time

    script = textwrap.dedent(
        """
        import sys
        from services.common.bus import ZenohBus
        from services.common.zenoh_config import build_zenoh_config
        config = build_zenoh_config(mode="client", connect=["tcp/127.0.0.1:9"],
                                    multicast_scouting=False)
        print("opening", flush=True)
        try:
            ZenohBus(config)
        except KeyboardInterrupt:
            sys.exit(130)
        sys.exit(1)
        """
    )
    child = subprocess.Popen(
        [sys.executable, "-c", script], cwd=REPO, stdout=subprocess.PIPE, text=True
    )
    try:
        assert child.stdout is not None
        assert child.stdout.readline().strip() == "opening"
        time.sleep(0.5)  # into the blocking open; an earlier signal would pass the test too
        child.send_signal(signal.SIGINT)
        assert child.wait(timeout=30) == 130
    finally:
        child.kill()
        child.wait()


def test_close_session_closes_a_real_router_session_in_time():
    from services.common.zenoh_config import close_session, start_router
    from tests.processes import free_tcp_endpoint

    session = start_router(free_tcp_endpoint())
    assert close_session(session, timeout_s=5.0)
    assert session.is_closed()


def test_close_session_gives_up_on_a_close_that_does_not_return(capfd):
    """The bound itself (a session that hangs in close cannot be made on demand: the close
    here waits on an event instead), and the stacks dumped to stderr for the log."""
    import threading

    from services.common.zenoh_config import close_session

    released = threading.Event()

    class Stuck:
        def close(self) -> None:
            released.wait(10.0)

    try:
        assert close_session(Stuck(), timeout_s=0.2) is False  # type: ignore[arg-type]
    finally:
        released.set()
    assert "in close" in capfd.readouterr().err  # the stuck thread's frame, by name
