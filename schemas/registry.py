"""Which model travels on which key, its JSON Schema, and the JSON codec.

Liveliness keys (``railstep/alive/<service>``) carry no payload and so have no model here.
"""

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from pydantic import ValidationError

from schemas import keys, rates
from schemas.errors import KeyExprError, MessageError
from schemas.messages import (
    SCHEMA_NAMESPACE,
    Heartbeat,
    JointCommand,
    JointCommands,
    JointState,
    LogRecord,
    Message,
    Milestone,
    NavigatorGoal,
    NavigatorPlan,
    RobotState,
    RobotTicks,
    Steer,
    StepRequest,
    StopCommand,
    Target,
)


@dataclass(frozen=True)
class Topic:
    """One stream of the contract: its key expression, model and nominal rate (Hz, None if
    event-driven)."""

    key_expr: str
    model: type[Message]
    rate_hz: float | None
    description: str


TOPICS: tuple[Topic, ...] = (
    Topic(keys.TARGET_KEY, Target, None, "pose goal from the api, operator or a replay"),
    Topic(keys.HEARTBEAT_KEY, Heartbeat, rates.HEARTBEAT_RATE_HZ, "operator dead-man"),
    Topic(keys.STOP_KEY, StopCommand, None, "stop walking now"),
    Topic(keys.STEER_KEY, Steer, None, "streamed stick, body frame, fractions in [-1, 1]"),
    Topic(keys.MILESTONE_KEY, Milestone, rates.MILESTONE_RATE_HZ, "navigator planner steps"),
    Topic(keys.STEP_REQUEST_KEY, StepRequest, rates.MILESTONE_RATE_HZ, "pattern generator asks"),
    Topic(keys.PLAN_KEY, NavigatorPlan, None, "navigator's plan: steps ahead, rail, landing area"),
    Topic(
        keys.NAVIGATOR_GOAL_KEY,
        NavigatorGoal,
        rates.NAVIGATOR_GOAL_RATE_HZ,
        "navigator's goal memory, latched",
    ),
    Topic(keys.ROBOT_STATE_KEY, RobotState, rates.ROBOT_STATE_RATE_HZ, "robot measured state"),
    Topic(keys.ROBOT_VIEW_KEY, RobotState, rates.ROBOT_VIEW_RATE_HZ, "robot state, decimated"),
    Topic(keys.JOINT_COMMAND_KEY, JointCommand, rates.JOINT_COMMAND_RATE_HZ, "joint targets"),
    Topic(keys.JOINT_STATE_KEY, JointState, rates.JOINT_STATE_RATE_HZ, "joint measurements"),
    Topic(keys.LOG_KEY_EXPR, LogRecord, None, "log lines, one key per service"),
    # The recorder's blocks (contract v2): recorded as the per-tick keys above, never as such.
    Topic(keys.ROBOT_TICKS_KEY, RobotTicks, rates.ROBOT_TICKS_RATE_HZ, "robot ticks, in blocks"),
    Topic(
        keys.JOINT_COMMANDS_KEY, JointCommands, rates.ROBOT_TICKS_RATE_HZ, "joint commands, blocks"
    ),
)

_FIXED_TOPICS: Mapping[str, Topic] = MappingProxyType(
    {topic.key_expr: topic for topic in TOPICS if "*" not in topic.key_expr}
)
_LOG_TOPIC = next(topic for topic in TOPICS if topic.model is LogRecord)


def topic_for_key(key: str) -> Topic:
    """The topic a concrete key (optionally prefixed) belongs to; KeyExprError if none."""
    canonical = keys.canonical_key(key)
    topic = _FIXED_TOPICS.get(canonical)
    if topic is not None:
        return topic
    if canonical.startswith(keys.LOG_KEY_ROOT + "/"):
        keys.parse_log_key(canonical)
        return _LOG_TOPIC
    raise KeyExprError(f"{key}: no message is defined for this key")


def model_for_key(key: str) -> type[Message]:
    """The message model published on ``key``."""
    return topic_for_key(key).model


def schema_name(model: type[Message]) -> str:
    """The schema name recorded in MCAP files, e.g. ``railstep.RobotState``."""
    return f"{SCHEMA_NAMESPACE}.{model.__name__}"


def json_schema(model: type[Message]) -> dict[str, Any]:
    """The JSON Schema of ``model`` (draft 2020-12, as pydantic generates it), titled with its
    schema name."""
    schema = model.model_json_schema()
    schema["title"] = schema_name(model)
    return schema


def json_schemas() -> dict[str, dict[str, Any]]:
    """Every topic's key expression mapped to its model's JSON Schema."""
    return {topic.key_expr: json_schema(topic.model) for topic in TOPICS}


def encode(message: Message) -> bytes:
    """Compact UTF-8 JSON of ``message``."""
    if not isinstance(message, Message):
        raise MessageError(f"cannot encode {type(message).__name__}: not a railstep message")
    return message.model_dump_json().encode()


def _describe(error: ValidationError) -> str:
    parts = []
    for detail in error.errors(include_url=False):
        location = ".".join(str(chunk) for chunk in detail["loc"]) or "<message>"
        parts.append(f"{location}: {detail['msg']}")
    return "; ".join(parts)


def decode(key: str, payload: bytes | bytearray | memoryview | str) -> Message:
    """Validate ``payload`` (JSON) as the model of ``key``; MessageError if anything is off."""
    model = model_for_key(key)
    if isinstance(payload, memoryview):
        payload = payload.tobytes()
    try:
        message = model.model_validate_json(payload)
    except ValidationError as error:
        raise MessageError(f"{key}: malformed {model.__name__}: {_describe(error)}") from error
    if isinstance(message, LogRecord) and message.service != keys.parse_log_key(key):
        raise MessageError(f"{key}: LogRecord from service {message.service!r} on another's key")
    return message


def check_key_for(key: str, message: Message) -> None:
    """Raise MessageError unless ``message`` is of the model defined for ``key``."""
    model = model_for_key(key)
    if type(message) is not model:
        raise MessageError(f"{key}: expects {model.__name__}, got {type(message).__name__}")
