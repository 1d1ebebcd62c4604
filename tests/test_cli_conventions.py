"""The command-line conventions every railstep command keeps: --version, -v/-q on every
subcommand, RAILSTEP_LOG_LEVEL, defaults in every --help."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import pytest

from operator_cli.cli import SUBCOMMANDS, build_parser
from services.common.cli import railstep_version
from tests.test_bus import free_tcp_endpoint


def railstep(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "operator_cli.cli", *args],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, **(env or {})},
    )


def test_version():
    result = railstep("--version")
    assert result.returncode == 0
    assert result.stdout.strip() == f"railstep {railstep_version()}" != "railstep unknown"


@pytest.mark.parametrize("command", sorted(SUBCOMMANDS))
def test_every_subcommand_has_verbose_quiet_and_shows_defaults(command):
    result = railstep(command, "--help")
    assert result.returncode == 0, result.stderr
    text = " ".join(result.stdout.split())
    assert "-v, --verbose" in text and "-q, --quiet" in text
    options_with_defaults = {
        "up": "--port",
        "navigator": "--deadman-timeout",
        "recorder": "--compression",
        "api": "--port",
        "replay": "--rate",
    }
    if command in options_with_defaults:
        option = options_with_defaults[command]
        after = text[text.index(option, text.index("options:")) :]
        assert "default" in after[: after.find(" --", len(option))], (command, option)


def test_a_bad_log_level_is_refused_in_one_line():
    result = railstep("plan", "--help", env={"RAILSTEP_LOG_LEVEL": "loud"})
    assert result.returncode == 0  # --help answers before anything runs
    result = railstep("figures", "--out", "/nonexistent-x", env={"RAILSTEP_LOG_LEVEL": "loud"})
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        "railstep figures: RAILSTEP_LOG_LEVEL='loud' is not a log level: "
        "use one of debug, info, warning, error, critical"
    ]


def _router_log(*flags: str, env: dict[str, str] | None = None) -> str:
    """Start the router with ``flags``, stop it, and return what it logged."""
    endpoint = free_tcp_endpoint()
    process = subprocess.Popen(
        [sys.executable, "-m", "services.router", "--listen", endpoint, *flags],
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})},
    )
    try:
        assert process.stderr is not None
        if "-q" not in flags and (env or {}).get("RAILSTEP_LOG_LEVEL") != "error":
            line = process.stderr.readline()  # the router says it routes once it does
            assert "routing on" in line, line
        else:
            import time

            time.sleep(2.0)  # long enough to have said it at info
    finally:
        process.send_signal(signal.SIGTERM)
        _, rest = process.communicate(timeout=30)
    assert process.returncode == 0, rest
    return rest


def test_quiet_and_the_log_level_variable_silence_info_lines():
    assert "routing on" not in _router_log("-q")
    assert "routing on" not in _router_log(env={"RAILSTEP_LOG_LEVEL": "error"})
    _router_log("-v")  # accepted, and info lines still show


@pytest.mark.parametrize(
    ("command", "option", "value"),
    [
        ("navigator", "--workspace-radius", "-1"),
        ("navigator", "--workspace-radius", "nan"),
        ("navigator", "--deadman-timeout", "0"),
        ("robot", "--command-wait", "-0.1"),
        ("robot", "--command-timeout", "inf"),
        ("robot", "--speed", "-5"),
    ],
)
def test_a_number_out_of_its_range_is_refused_before_anything_starts(
    command, option, value, capsys
):
    parser = build_parser(command)
    with pytest.raises(SystemExit) as exit_info:
        parser.parse_args([command, option, value])
    assert exit_info.value.code == 2
    error = capsys.readouterr().err.strip().splitlines()[-1]
    assert option in error and value in error, error
