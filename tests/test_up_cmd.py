"""`railstep up`'s process table: what each service is started with."""

import argparse

import pytest

from operator_cli import up_cmd
from services.common.allocator import jemalloc_environment
from services.robot.options import COMMAND_LAG_TICKS


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    up_cmd.add_arguments(parser)
    return parser.parse_args(list(argv))


def robot_argv(args: argparse.Namespace) -> list[str]:
    [robot] = [spec for spec in up_cmd.process_specs(args) if spec.name == "robot"]
    return robot.argv


def flag(argv: list[str], name: str) -> str:
    return argv[argv.index(name) + 1]


def test_the_robot_gets_the_speed_and_command_lag_asked_for():
    argv = robot_argv(parse("--speed", "3", "--command-lag", "2"))
    assert flag(argv, "--speed") == "3.0"
    assert flag(argv, "--command-lag") == "2"


def test_by_default_the_robot_runs_in_its_own_default_lockstep():
    assert flag(robot_argv(parse()), "--command-lag") == str(COMMAND_LAG_TICKS)


def test_a_command_lag_the_robot_would_refuse_is_refused_before_anything_starts(capsys):
    with pytest.raises(SystemExit):
        parse("--command-lag", "7")
    assert "--command-lag" in capsys.readouterr().err


def test_the_recorder_is_started_on_jemalloc_where_it_is_installed(monkeypatch):
    monkeypatch.delenv("LD_PRELOAD", raising=False)
    [recorder] = [s for s in up_cmd.process_specs(parse()) if s.name == "recorder"]
    assert dict(recorder.env) == jemalloc_environment({})
    others = [s for s in up_cmd.process_specs(parse()) if s.name not in ("recorder", "api")]
    assert all(not s.env for s in others)


def test_the_api_is_started_with_its_python_objects_on_the_c_allocator(monkeypatch):
    monkeypatch.delenv("PYTHONMALLOC", raising=False)
    [api] = [s for s in up_cmd.process_specs(parse()) if s.name == "api"]
    assert dict(api.env) == {"PYTHONMALLOC": "malloc"}
    monkeypatch.setenv("PYTHONMALLOC", "debug")  # chosen already: kept
    [api] = [s for s in up_cmd.process_specs(parse()) if s.name == "api"]
    assert not api.env


def test_the_foxglove_bridge_serves_on_loopback_at_the_port_asked_for_and_0_turns_it_off():
    [bridge] = [
        s for s in up_cmd.process_specs(parse("--foxglove-port", "9123")) if s.name == "foxglove"
    ]
    assert flag(list(bridge.argv), "--port") == "9123"
    assert flag(list(bridge.argv), "--host") == "127.0.0.1"
    [default] = [s for s in up_cmd.process_specs(parse()) if s.name == "foxglove"]
    assert flag(list(default.argv), "--port") == "8765"
    assert "foxglove" not in {s.name for s in up_cmd.process_specs(parse("--foxglove-port", "0"))}
    # a viewer: the api's /health does not wait for it
    [api] = [s for s in up_cmd.process_specs(parse()) if s.name == "api"]
    assert "foxglove" not in api.argv


def test_a_foxglove_port_out_of_range_is_refused(capsys):
    with pytest.raises(SystemExit):
        parse("--foxglove-port", "70000")
    assert "--foxglove-port" in capsys.readouterr().err


@pytest.mark.parametrize(
    "asked", [[], ["--control-link", "off"], ["--control-link", "/run/x.sock"]]
)
def test_robot_and_pattern_generator_get_the_same_control_link(asked):
    specs = {s.name: s.argv for s in up_cmd.process_specs(parse(*asked))}
    expected = asked[1] if asked else "auto"
    assert flag(specs["robot"], "--control-link") == expected
    assert flag(specs["pattern-generator"], "--control-link") == expected
    # and the same bus, so "auto" resolves to one socket for both
    assert flag(specs["robot"], "--connect") == flag(specs["pattern-generator"], "--connect")
