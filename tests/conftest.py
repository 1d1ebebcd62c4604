"""The test session's environment: no bus credentials unless a test makes its own.

Services find the passwords `railstep up` wrote in the state directory (``$RAILSTEP_STATE_DIR``
or ``~/.local/state/railstep``), and a client presenting one is refused by an open router,
which most tests start. So the whole session points ``$RAILSTEP_STATE_DIR`` below a plain
file: nothing is found there and nothing can be written there (not even by root), so a test
that runs ``railstep up`` must say ``--state-dir`` (its own tmp dir) or ``--insecure``.
"""

import os
import tempfile
from pathlib import Path

import pytest

from services.common.zenoh_config import STATE_DIR_ENV, ZENOH_CONFIG_ENV

# Modules that start no process, open no socket or zenoh session and wait on no clock: pure
# algorithms, PyBullet DIRECT in process, the service cores in lockstep. `make test` runs them
# on every core (pytest-xdist), then the others one at a time; tests/test_pure_modules.py checks
# that none of these uses what would make it depend on the machine's load. A new module is
# not pure until it is listed here.
PURE_MODULES = frozenset(
    {
        "test_bus_log",
        "test_control_link_lag",
        "test_errors",
        "test_ik",
        "test_kill_metric",
        "test_mcap_chunk_index_spill",
        "test_navigator_deadlock",
        "test_navigator_edges",
        "test_navigator_geometry",
        "test_navigator_paper",
        "test_navigator_properties",
        "test_operator_core",
        "test_operator_hold",
        "test_operator_raw_terminal",
        "test_pattern_acceptance",
        "test_pattern_fallen",
        "test_pattern_fast_path",
        "test_pattern_generator",
        "test_pattern_node",
        "test_pattern_preview",
        "test_pattern_swing",
        "test_robot_kinematic",
        "test_robot_messages",
        "test_robot_model",
        "test_robot_pybullet",
        "test_robot_view",
        "test_roll_feedback",
        "test_schemas",
        "test_standing_drift",
        "test_targets",
        "test_walk_kinematic",
        "test_walk_pybullet",
        "test_walk_random",
        "test_walk_scenarios",
        "test_watchdog_takeover",
    }
)


def pytest_configure(config) -> None:
    """Point ``$RAILSTEP_STATE_DIR`` below a plain file and drop ``$ZENOH_CONFIG``."""
    blocker = Path(tempfile.mkdtemp(prefix="railstep-test-state-")) / "not-a-directory"
    blocker.write_text("tests give railstep up --state-dir or --insecure\n")
    os.environ[STATE_DIR_ENV] = str(blocker / "railstep")
    os.environ.pop(ZENOH_CONFIG_ENV, None)


# Modules that start a stack or services whose timing matters (walks, restarts, floods, soak,
# memory, delivery deadlines):
# `make test` runs these one after another on one pytest-xdist worker, never two at once,
# while the other worker takes the remaining modules that are not pure (in-process servers and
# buses, one-shot commands). Anything not listed here shares the machine with them.
EXCLUSIVE_MODULES = frozenset(
    {
        "test_bus_open_hint",
        "test_cli_conventions",
        "test_control_link_process",
        "test_failsafe_kills",
        "test_failsafe_network",
        "test_failsafe_robot",
        "test_foxglove_bridge",
        "test_fuzz_bus",
        "test_monitor_browser",
        "test_navigator_restart",
        "test_operator_stack_e2e",
        "test_recorder",
        "test_recorder_blocks",
        "test_robot_respawn",
        "test_robot_service_process",
        "test_security_flood",
        "test_security_http",
        "test_security_stack",
        "test_security_stop_path",
        "test_security_up",
        "test_security_zenoh",
        "test_pattern_answer_wait",
        "test_soak",
        "test_stack_e2e",
        "test_stack_netns",
        "test_steer_e2e",
    }
)


def pytest_collection_modifyitems(config, items) -> None:
    """Mark every test of a PURE_MODULES module ``pure``; put every test of an
    EXCLUSIVE_MODULES module in one xdist group (one worker, one test at a time)."""
    for item in items:
        module = item.module.__name__.rsplit(".", 1)[-1] if item.module is not None else ""
        if module in PURE_MODULES:
            item.add_marker(pytest.mark.pure)
        elif module in EXCLUSIVE_MODULES:
            item.add_marker(pytest.mark.xdist_group("exclusive"))
