"""Reading a scenario file, with one-line errors that name the offending field."""

from __future__ import annotations

import sys
from pathlib import Path

from pydantic import ValidationError

from schemas.errors import RailstepError
from schemas.scenario import Scenario


class ScenarioInputError(RailstepError, ValueError):
    """The scenario file cannot be read or does not follow the format.

    Attributes: `path` (as given, "-" for stdin) and `problem` (what is wrong, naming the
    field as 'field.path: message' when there is one).
    """

    def __init__(self, path: str, problem: str) -> None:
        super().__init__(f"{path}: {problem}")
        self.path, self.problem = path, problem


def load_scenario(path: str) -> Scenario:
    """The scenario in the JSON file `path` ("-": stdin); ScenarioInputError if unreadable
    or not a scenario."""
    try:
        text = sys.stdin.read() if path == "-" else Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise ScenarioInputError(path, f"cannot read: {error}") from error
    try:
        return Scenario.model_validate_json(text)
    except ValidationError as error:
        raise ScenarioInputError(path, describe_validation_error(error)) from error


def describe_validation_error(error: ValidationError) -> str:
    """The first problem, as 'field.path: message' (a JSON syntax error has no field)."""
    first = error.errors()[0]
    where = ".".join(str(part) for part in first["loc"]) or "document"
    more = error.error_count() - 1
    suffix = f" (and {more} more)" if more else ""
    return f"{where}: {first['msg']}{suffix}"
