"""Every key expression of railstep, and helpers to build and parse them.

All keys live under the root ``railstep``. A ``prefix`` puts the whole tree under another
root, e.g. ``prefix="replay"`` gives ``replay/railstep/target``, so a replay never mixes with
live traffic.
"""

import re

from schemas.errors import KeyExprError

ROOT = "railstep"

TARGET_KEY = "railstep/target"
HEARTBEAT_KEY = "railstep/operator/heartbeat"
STOP_KEY = "railstep/stop"
STEER_KEY = "railstep/steer"
MILESTONE_KEY = "railstep/milestone"
STEP_REQUEST_KEY = "railstep/navigator/request"
PLAN_KEY = "railstep/navigator/plan"
# The navigator's goal memory (NavigatorGoal): what it steers to, latched for the next one.
NAVIGATOR_GOAL_KEY = "railstep/navigator/goal"
ROBOT_STATE_KEY = "railstep/robot/state"
# The same RobotState decimated to ROBOT_VIEW_RATE_HZ for consumers that need no 200 Hz.
ROBOT_VIEW_KEY = "railstep/robot/view"
JOINT_COMMAND_KEY = "railstep/joint/command"
JOINT_STATE_KEY = "railstep/joint/state"

# Blocks for the recorder (contract v2): the robot's ticks (each tick's RobotState and joint
# measurements) and the pattern generator's joint commands, ROBOT_TICKS_PER_BLOCK at a time.
# The recorder writes each tick back as the per-tick keys below, so recordings keep the
# per-tick channels; live, nobody puts railstep/joint/state any more.
ROBOT_TICKS_KEY = "railstep/robot/ticks"
JOINT_COMMANDS_KEY = "railstep/joint/commands"
BLOCK_KEYS = {
    ROBOT_TICKS_KEY: (ROBOT_STATE_KEY, JOINT_STATE_KEY),
    JOINT_COMMANDS_KEY: (JOINT_COMMAND_KEY,),
}
"""Each block key and the per-tick keys its ticks are recorded as."""

# Keys whose puts must never be dropped under load (zenoh congestion control BLOCK): the
# commands (a lost stop or target is a wrong robot), and the recorder's blocks (a lost block is
# ROBOT_TICKS_PER_BLOCK ticks missing from the recording), and the navigator's goal memory (a
# lost change is a restarted navigator on the wrong goal until its refresh). The periodic
# states drop their stalest samples instead.
RELIABLE_KEYS = frozenset(
    {STOP_KEY, TARGET_KEY, ROBOT_TICKS_KEY, JOINT_COMMANDS_KEY, NAVIGATOR_GOAL_KEY}
)

# Latched keys: latches (Bus.latch) in other processes hold the newest message on each and
# answer a query on that same key with it (Bus.get_latest), so a process that (re)starts reads
# what it last published. The robot's view (the robot state at ROBOT_VIEW_RATE_HZ, so latching
# it costs the latches no 200 Hz stream): a robot killed and restarted respawns where it was,
# its clock going on (the view is at most ROBOT_VIEW_MAX_PERIOD_S behind its last state). The
# navigator's goal: a navigator killed and restarted goes on to the goal (or stays stopped).
# Latched by the api and the recorder (either one suffices).
RESPAWN_KEY = ROBOT_VIEW_KEY
LATCHED_KEYS = (
    RESPAWN_KEY,
    NAVIGATOR_GOAL_KEY,  # goalmem
)

# Per-service keys: railstep/log/<service>, railstep/alive/<service>.
LOG_KEY_ROOT = "railstep/log"
ALIVE_KEY_ROOT = "railstep/alive"
LOG_KEY_EXPR = "railstep/log/*"
ALIVE_KEY_EXPR = "railstep/alive/*"
ALL_KEY_EXPR = "railstep/**"
# The navigator's liveliness name (the source of the stops it decides itself).
NAVIGATOR_SERVICE = "navigator"

# A service name is one key chunk: no '/', no wildcard or selector characters.
_SERVICE_NAME = re.compile(r"[A-Za-z0-9_\-]+")
_PREFIX = re.compile(r"[A-Za-z0-9_\-]+(/[A-Za-z0-9_\-]+)*")


def check_service_name(service: str) -> str:
    """Return ``service`` if it is a valid single-chunk service name, else raise KeyExprError."""
    if not isinstance(service, str) or not _SERVICE_NAME.fullmatch(service):
        raise KeyExprError(f"invalid service name {service!r}: use letters, digits, '_' or '-'")
    return service


def check_prefix(prefix: str) -> str:
    """Return ``prefix`` ('' or chunks like 'replay' / 'replay/run1'), else raise KeyExprError."""
    if prefix and not _PREFIX.fullmatch(prefix):
        raise KeyExprError(f"invalid key prefix {prefix!r}: chunks of letters, digits, '_', '-'")
    return prefix


def with_prefix(key: str, prefix: str = "") -> str:
    """Put a canonical ``railstep/...`` key (or key expression) under ``prefix``."""
    if key != ROOT and not key.startswith(ROOT + "/"):
        raise KeyExprError(f"{key!r} is not under the {ROOT!r} root")
    return f"{check_prefix(prefix)}/{key}" if prefix else key


def split_prefix(key: str) -> tuple[str, str]:
    """Split ``replay/railstep/target`` into ``("replay", "railstep/target")``.

    The canonical part starts at the first chunk equal to ``railstep``.
    """
    chunks = key.split("/")
    try:
        root_index = chunks.index(ROOT)
    except ValueError:
        raise KeyExprError(f"{key!r} has no {ROOT!r} chunk") from None
    return "/".join(chunks[:root_index]), "/".join(chunks[root_index:])


def canonical_key(key: str) -> str:
    """The key without its prefix: ``replay/railstep/target`` -> ``railstep/target``."""
    return split_prefix(key)[1]


def log_key(service: str, prefix: str = "") -> str:
    """``railstep/log/<service>``: where ``service`` publishes its LogRecords."""
    return with_prefix(f"{LOG_KEY_ROOT}/{check_service_name(service)}", prefix)


def alive_key(service: str, prefix: str = "") -> str:
    """``railstep/alive/<service>``: the liveliness token of ``service``."""
    return with_prefix(f"{ALIVE_KEY_ROOT}/{check_service_name(service)}", prefix)


def _parse_service_key(key: str, root: str) -> str:
    canonical = canonical_key(key)
    head, _, service = canonical.rpartition("/")
    if head != root:
        raise KeyExprError(f"{key!r} is not of the form {root}/<service>")
    return check_service_name(service)


def parse_log_key(key: str) -> str:
    """The service name in ``[prefix/]railstep/log/<service>``."""
    return _parse_service_key(key, LOG_KEY_ROOT)


def parse_alive_key(key: str) -> str:
    """The service name in ``[prefix/]railstep/alive/<service>``."""
    return _parse_service_key(key, ALIVE_KEY_ROOT)


def alive_key_expr(prefix: str = "") -> str:
    """``railstep/alive/*`` under ``prefix``: every service's liveliness token."""
    return with_prefix(ALIVE_KEY_EXPR, prefix)
