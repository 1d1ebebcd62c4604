"""``railstep log export``: one topic's messages as CSV, nested fields flattened into columns.

Columns: ``log_time_ns`` (receive time), ``publish_time_ns`` (the sender's stamp), then every
field in order of first appearance, nested objects joined with ``.`` (``contacts.left``) and
arrays indexed (``base.0`` ... ``base.5``). Joint vectors are named by joint: a message with
``names`` (JointState, JointCommand; without them, as the contract's v2 sends them, by
schemas.JOINT_NAMES) gives ``positions.left_knee`` rather than ``positions.3``, and its
``names`` are not repeated as columns. A null is an empty cell; booleans are
``true``/``false`` as in the JSON.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any, TextIO

from operator_cli.log_tools.reading import LogToolError, Reading
from schemas import JOINT_NAMES, JointCommand, JointState, schema_name

TIME_COLUMNS = ("log_time_ns", "publish_time_ns")


def flatten(value: Any, prefix: str = "") -> dict[str, Any]:
    """``{"a": {"b": [1, 2]}}`` -> ``{"a.b.0": 1, "a.b.1": 2}``; scalars stay as they are."""
    if isinstance(value, dict):
        out: dict[str, Any] = {}
        for key, item in value.items():
            out.update(flatten(item, f"{prefix}.{key}" if prefix else str(key)))
        return out
    if isinstance(value, list):
        out = {}
        for index, item in enumerate(value):
            out.update(flatten(item, f"{prefix}.{index}" if prefix else str(index)))
        return out
    return {prefix or "value": value}


JOINT_SCHEMAS = frozenset(schema_name(model) for model in (JointState, JointCommand))


def name_joint_vectors(payload: dict[str, Any], schema: str = "") -> dict[str, Any]:
    """``{"names": [a, b], "positions": [1, 2]}`` -> ``{"positions": {a: 1, b: 2}}``: every list
    as long as ``names`` is keyed by joint name; other payloads are returned as they are. A
    joint message (``schema`` railstep.JointState or railstep.JointCommand) without names (the
    contract's v2) is named by schemas.JOINT_NAMES."""
    names = payload.get("names")
    if names is None and schema in JOINT_SCHEMAS:
        names = list(JOINT_NAMES)
    if not (isinstance(names, list) and names and all(isinstance(n, str) for n in names)):
        return payload
    if len(set(names)) != len(names):
        return payload
    named: dict[str, Any] = {}
    for key, value in payload.items():
        if key == "names":
            continue
        if isinstance(value, list) and len(value) == len(names):
            named[key] = dict(zip(names, value, strict=True))
        else:
            named[key] = value
    return named


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value) if isinstance(value, float) else str(value)


def write_csv(rows: Iterable[dict[str, Any]], out: TextIO) -> int:
    """Write flattened ``rows`` with the union of their columns; returns the row count."""
    rows = list(rows)
    columns: dict[str, None] = dict.fromkeys(TIME_COLUMNS)
    for row in rows:
        columns.update(dict.fromkeys(row))
    # A null where other rows hold an array or object (RobotState.cop) is not a column of its
    # own: its cells stay empty under the flattened columns.
    for column in [c for c in columns if any(k.startswith(c + ".") for k in columns)]:
        if all(row.get(column) is None for row in rows):
            del columns[column]
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow(_cell(row.get(column)) for column in columns)
    return len(rows)


def topic_rows(reading: Reading, topic: str) -> list[dict[str, Any]]:
    """The flattened messages of ``topic``; LogToolError naming the topics there are if absent."""
    rows = []
    topics: set[str] = set()
    for record in reading.records():
        topics.add(record.topic)
        if record.topic != topic:
            continue
        try:
            payload = json.loads(record.data)
        except ValueError:
            raise LogToolError(f"{reading.path}: a message on {topic} is not JSON") from None
        row = {"log_time_ns": record.log_time_ns, "publish_time_ns": record.publish_time_ns}
        if isinstance(payload, dict):
            payload = name_joint_vectors(payload, record.schema_name)
        row.update(flatten(payload))
        rows.append(row)
    if topic not in topics:
        known = ", ".join(sorted(topics)) or "none"
        raise LogToolError(f"{reading.path}: no topic {topic!r} (topics: {known})")
    return rows


def export_csv(path: str | Path, topic: str, output: str | Path) -> tuple[int, Reading]:
    """Write ``topic`` of ``path`` as CSV to ``output`` ('-' = stdout); returns the row count."""
    import sys

    reading = Reading(Path(path))
    rows = topic_rows(reading, topic)
    if str(output) == "-":
        return write_csv(rows, sys.stdout), reading
    try:
        with open(output, "w", newline="") as out:
            return write_csv(rows, out), reading
    except OSError as error:
        raise LogToolError(f"cannot write {output}: {error.strerror or error}") from None
