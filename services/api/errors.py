"""Turning every bad request into a JSON answer that names the problem, never a 500.

FastAPI's own validation-error body echoes the offending input: a NaN or infinity there makes
its JSON encoder (``allow_nan=False``) raise, and the client gets a 500. Everything echoed here
goes through ``json_safe`` first.
"""

import json
import logging
import math
from collections.abc import Callable, Coroutine
from typing import Any

from fastapi import Request, Response
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from fastapi.routing import APIRoute

logger = logging.getLogger("railstep.api")

_MAX_ECHO_CHARS = 200  # an echoed input is a hint, not a copy of a 64 KiB body
_MAX_ECHO_DEPTH = 8
_MAX_ECHO_ITEMS = 20
_MAX_ECHO_INT = 10**18  # larger ints are shown by size: converting them to text is costly


def json_safe(value: object, depth: int = 0) -> object:
    """``value`` reduced to something ``json.dumps(allow_nan=False)`` always accepts.

    Non-finite floats become the strings 'nan', 'inf', '-inf'; bytes, long strings, deep or
    long containers and unknown objects are shortened to a readable text.
    """
    if value is None or isinstance(value, bool):
        return value
    if isinstance(value, int):
        return value if abs(value) <= _MAX_ECHO_INT else f"<integer of {value.bit_length()} bits>"
    if isinstance(value, float):
        return value if math.isfinite(value) else str(value)
    if isinstance(value, str):
        return _shorten(value)
    if isinstance(value, bytes | bytearray):
        return _shorten(bytes(value).decode("utf-8", errors="replace"))
    if depth >= _MAX_ECHO_DEPTH:
        return "..."
    if isinstance(value, dict):
        items = list(value.items())[:_MAX_ECHO_ITEMS]
        return {_shorten(str(key)): json_safe(item, depth + 1) for key, item in items}
    if isinstance(value, list | tuple | set | frozenset):
        return [json_safe(item, depth + 1) for item in list(value)[:_MAX_ECHO_ITEMS]]
    return _shorten(repr(value))


def _shorten(text: str) -> str:
    """``text`` cut to ``_MAX_ECHO_CHARS``, lone surrogates (which JSON parses but UTF-8
    cannot encode) written as backslash escapes (``\\ud800`` for U+D800)."""
    text = text if len(text) <= _MAX_ECHO_CHARS else text[:_MAX_ECHO_CHARS] + "..."
    return text.encode("utf-8", "backslashreplace").decode("utf-8")


def describe_error(error: dict[str, Any]) -> dict[str, Any]:
    """One FastAPI/pydantic error as a JSON-safe item: type, loc, msg, input (if any)."""
    msg = str(error.get("msg", "invalid"))
    loc = [part if isinstance(part, int) else str(part) for part in error.get("loc", ())]
    context = error.get("ctx") or {}
    if error.get("type") == "json_invalid" and "error" in context:
        # FastAPI puts the parser's character offset in loc: a place in the text, not a field.
        position = loc.pop() if len(loc) == 2 and isinstance(loc[1], int) else -1
        where = f" at character {position}" if position >= 0 else ""
        msg = f"invalid JSON{where}: {context['error']}"
    item: dict[str, Any] = {"type": str(error.get("type", "invalid")), "loc": loc, "msg": msg}
    if "input" in error and error.get("type") != "json_invalid":
        item["input"] = json_safe(error["input"])
    return item


def summarize(items: list[dict[str, Any]]) -> str:
    """One line naming every problem: 'body.x: Input should be a finite number; ...'."""
    parts = []
    for item in items:
        where = ".".join(str(part) for part in item["loc"])
        parts.append(f"{where}: {item['msg']}" if where else item["msg"])
    return "; ".join(parts) or "invalid request"


def validation_body(errors: list[Any], content_type: str | None = None) -> dict[str, Any]:
    """The 422 body for ``errors`` (a RequestValidationError's), JSON-safe whatever they hold."""
    items = [
        describe_error(error if isinstance(error, dict) else {"msg": str(error)})
        for error in errors
    ]
    if content_type is not None and not _is_json_type(content_type):
        items.insert(
            0,
            {
                "type": "content_type",
                "loc": ["header", "content-type"],
                "msg": f"expected application/json, got {_shorten(content_type)!r}"
                if content_type
                else "no Content-Type header: send the body as application/json",
            },
        )
    return {"detail": items, "message": summarize(items)}


def _is_json_type(content_type: str) -> bool:
    media = content_type.split(";", 1)[0].strip().lower()
    return media == "application/json" or (
        media.startswith("application/") and media.endswith("+json")
    )


async def validation_error_handler(request: Request, exc: Exception) -> Response:
    """422 with a JSON-safe body naming each problem."""
    errors = exc.errors() if isinstance(exc, RequestValidationError) else [{"msg": str(exc)}]
    content_type = request.headers.get("content-type", "") if _has_body(request) else None
    try:
        body = validation_body(list(errors), content_type)
    except Exception:  # never let the error report itself become a 500
        logger.exception("could not describe a validation error")
        body = {"detail": [], "message": "invalid request"}
    return JSONResponse(status_code=422, content=body)


def _has_body(request: Request) -> bool:
    return request.method in ("POST", "PUT", "PATCH")


async def unexpected_error_handler(request: Request, exc: Exception) -> Response:
    """Last resort: log the bug, answer JSON rather than a bare text 500."""
    logger.error("%s %s failed", request.method, request.url.path, exc_info=exc)
    return JSONResponse(status_code=500, content={"detail": "internal error (see the api log)"})


class _StrictJSONError(json.JSONDecodeError):
    """What the strict parser raises: FastAPI turns a JSONDecodeError into a 422."""

    def __init__(self, message: str) -> None:
        super().__init__(message, "", 0)
        self.pos = -1  # the hooks do not know where they are in the text
        self.msg = message  # without JSONDecodeError's ': line 1 column 1' suffix


def _reject_constant(name: str) -> float:
    raise _StrictJSONError(f"{name} is not a JSON number: numbers must be finite")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise _StrictJSONError(f"number {_shorten(text)} is out of range: numbers must be finite")
    return value


def _no_duplicate_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    result: dict[str, Any] = {}
    for key, value in pairs:
        if key in result:
            raise _StrictJSONError(f"duplicate key {_shorten(key)!r}")
        result[key] = value
    return result


def parse_json_strict(body: bytes) -> Any:
    """Parse a JSON body refusing what Python's json module lets through.

    NaN, Infinity and numbers that overflow a float (1e400) are not finite; duplicate keys
    are ambiguous. Every failure, including nesting too deep to parse and integers too long
    to convert, is raised as a JSONDecodeError.
    """
    try:
        return json.loads(
            body,
            parse_constant=_reject_constant,
            parse_float=_finite_float,
            object_pairs_hook=_no_duplicate_keys,
        )
    except json.JSONDecodeError:
        raise
    except RecursionError:
        raise _StrictJSONError("nesting too deep") from None
    except ValueError as error:  # bad UTF-8, an integer beyond Python's digit limit
        raise _StrictJSONError(_shorten(str(error))) from None


class StrictJSONRequest(Request):
    """A Request whose ``json()`` is ``parse_json_strict``."""

    async def json(self) -> Any:
        """The body parsed once by ``parse_json_strict`` (duplicate keys, NaN and lone surrogates
        refused)."""
        if not hasattr(self, "_strict_json"):
            self._strict_json = parse_json_strict(await self.body())
        return self._strict_json


class StrictJSONRoute(APIRoute):
    """An APIRoute whose body is parsed by ``parse_json_strict``."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        """FastAPI's handler for the route, with the request wrapped as a StrictJSONRequest."""
        handler = super().get_route_handler()

        async def strict_handler(request: Request) -> Response:
            return await handler(StrictJSONRequest(request.scope, request.receive))

        return strict_handler
