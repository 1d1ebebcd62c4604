"""A block's per-tick messages as JSON, cut out of the block's own JSON: no Zenoh, no files.

Why: the recorder writes each tick of a RobotTicks or JointCommands block as the per-tick
messages it holds (``railstep/robot/state``, ``railstep/joint/state``,
``railstep/joint/command``). Encoding each of them again with pydantic cost ~35 us a tick,
more than the rest of the recording; the block's payload already holds each tick's state and
command as JSON, validated with the block.

How it stays right: ``slice_robot_ticks`` and ``slice_joint_commands`` take the payload only
if it has the compact form the publishers' pydantic encoder writes (every key in model order,
no whitespace between the block's and the ticks' fields, each tick a match of one pattern from
the first byte of the payload to the last); anything else (another encoder, whitespace,
a duplicate key at the block's or a tick's level) gives None and the caller encodes the
validated messages instead. The payload is sliced only *after* it was validated as a whole, so
each slice is the very JSON text pydantic accepted as that tick's RobotState or JointCommand:
it decodes to the same message and validates against the same JSON Schema. A joint state is
put together from its tick's ``t``, ``positions`` and ``velocities`` texts, in JointState's
field order. For pydantic's own output the slices are byte for byte what encoding the message
again gives (``tests/test_recorder_block_json.py``).

The patterns find an object's end by its braces, so they hold only while the sliced models
have no string fields whose text could hold a brace: checked on import (``SLICEABLE``; the
joint names a v1 command may carry are checked equal to schemas.JOINT_NAMES, brace free).
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from typing import Any

from schemas import JOINT_NAMES
from schemas.messages import JointCommand, RobotState
from schemas.registry import json_schema

_NUMBER = re.compile(rb"-?(?:0|[1-9][0-9]*)(?:\.[0-9]+)?(?:[eE][+-]?[0-9]+)?")
_BLOCK_START = b'{"t":'
_TICKS = b',"ticks":['
_BLOCK_END = b"]}"


def _string_fields(schema: Any, path: str = "") -> Iterator[str]:
    """Paths of every string-typed value in a JSON Schema (refs not followed: none here)."""
    if isinstance(schema, dict):
        if schema.get("type") == "string":
            yield path
        for key, value in schema.items():
            yield from _string_fields(value, f"{path}/{key}")
    elif isinstance(schema, list):
        for index, value in enumerate(schema):
            yield from _string_fields(value, f"{path}/{index}")


def _sliceable() -> bool:
    names_are_brace_free = not any("{" in name or "}" in name for name in JOINT_NAMES)
    state_strings = list(_string_fields(json_schema(RobotState)))
    command_strings = [
        path
        for path in _string_fields(json_schema(JointCommand))
        if not path.startswith("/properties/names/")
    ]
    return names_are_brace_free and not state_strings and not command_strings


SLICEABLE = _sliceable()
"""Whether the models sliced here have no free strings (else every block is encoded again)."""


def _ticks_start(payload: bytes) -> int | None:
    """Where the first tick of a compact block ``payload`` starts, or None."""
    if not payload.startswith(_BLOCK_START) or not payload.endswith(_BLOCK_END):
        return None
    ticks = payload.find(_TICKS)
    if ticks < 0 or _NUMBER.fullmatch(payload, len(_BLOCK_START), ticks) is None:
        return None
    return ticks + len(_TICKS)


def _separator(payload: bytes, position: int, last: bool) -> int | None:
    """Where the next tick starts after a tick ending at ``position`` (the payload's length
    after the last), or None."""
    if last:
        return position + len(_BLOCK_END) if position + len(_BLOCK_END) == len(payload) else None
    return position + 1 if payload.startswith(b",", position) else None


def slice_robot_ticks(payload: bytes, stamps: list[float]) -> list[tuple[bytes, bytes]] | None:
    """Each tick's (RobotState JSON, JointState JSON) cut from a RobotTicks ``payload`` that
    validated as a block of ticks whose states are stamped ``stamps`` (s); None unless it has
    the compact form (then encode the validated messages)."""
    position = _ticks_start(payload) if SLICEABLE else None
    if position is None:
        return None
    out = []
    for index, stamp in enumerate(stamps):
        # Between the keys only numbers: a key found is the tick's own (no string values, no
        # RobotState key named so), and a slice holding a quote is a duplicate key: refused.
        if not payload.startswith(b'{"state":{"t":', position):
            return None
        state_start = position + 9
        state_end = payload.find(b'},"positions":[', state_start) + 1
        t_end = payload.find(b",", state_start + 5, state_end)
        positions_end = payload.find(b'],"velocities":[', state_end) + 1
        velocities_end = payload.find(b'],"age_s":', positions_end) + 1
        tick_end = payload.find(b"}", velocities_end) + 1
        if not (state_start < t_end < state_end < positions_end < velocities_end < tick_end):
            return None
        state = payload[state_start:state_end]
        t = payload[state_start + 5 : t_end]
        positions = payload[state_end + 13 : positions_end]
        velocities = payload[positions_end + 14 : velocities_end]
        age = payload[velocities_end + 9 : tick_end - 1]
        if b'"state"' in state or b'"' in positions or b'"' in velocities or b'"' in age:
            return None
        if _NUMBER.fullmatch(t) is None or float(t) != stamp:  # a duplicate "t" in the state
            return None
        joints = b'{"t":' + t + b',"positions":' + positions + b',"velocities":' + velocities
        out.append((state, joints + b"}"))
        position = _separator(payload, tick_end, index == len(stamps) - 1)
        if position is None:
            return None
    return out


def slice_joint_commands(payload: bytes, count: int) -> list[bytes] | None:
    """Each tick's JointCommand JSON cut from a JointCommands ``payload`` that validated as a
    block of ``count`` commands; None unless it has the compact form."""
    position = _ticks_start(payload) if SLICEABLE else None
    if position is None:
        return None
    out = []
    for index in range(count):
        if not payload.startswith(b'{"command":{', position):
            return None
        command_start = position + 11
        command_end = payload.find(b'},"age_s":', command_start) + 1
        tick_end = payload.find(b"}", command_end) + 1
        if not command_start < command_end < tick_end:
            return None
        command = payload[command_start:command_end]
        if b'"command"' in command or b'"' in payload[command_end + 9 : tick_end - 1]:
            return None
        out.append(command)
        position = _separator(payload, tick_end, index == count - 1)
        if position is None:
            return None
    return out
