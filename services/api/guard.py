"""The hook every command request (POST) goes through before it reaches the bus.

``command_guard`` checks the bearer token when one is configured (401 with
``WWW-Authenticate: Bearer``), then rate-limits per client and route (429 with
``Retry-After``). Refusals have a budget of their own per client: past it a client without
the token gets 429 instead of 401, and is no longer logged, so a flood of bad tokens can
neither fill the log (and the bus, where warnings go) nor spend a real client's budget.
Its configuration is the app's ``ApiSettings`` (``app.state.settings``); its state (the
buckets) lives in ``app.state`` beside it.

Clients are told apart by the peer address of their connection: behind a reverse proxy every
client is the proxy (no ``X-Forwarded-For`` is trusted, since any client can send one).
"""

import logging
import math
import threading
from typing import Annotated, Any

from fastapi import Depends, HTTPException, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from starlette.requests import HTTPConnection

from services.api.auth import BearerToken, bearer_of
from services.api.models import ErrorReport
from services.api.ratelimit import RateLimit, RateLimiter
from services.api.settings import ApiSettings

logger = logging.getLogger("railstep.api")

# Declares the scheme in the OpenAPI (clients and schemathesis see it); the check is ours.
_bearer_scheme = HTTPBearer(auto_error=False, description="the api token ($RAILSTEP_API_TOKEN)")

GUARD_RESPONSES: dict[int | str, dict[str, Any]] = {
    401: {
        "model": ErrorReport,
        "description": "missing or wrong bearer token",
        "headers": {"WWW-Authenticate": {"description": "Bearer", "schema": {"type": "string"}}},
    },
    429: {
        "model": ErrorReport,
        "description": "too many commands from this client",
        "headers": {
            "Retry-After": {
                "description": "s until the next command would be accepted",
                "schema": {"type": "string", "pattern": "^[0-9]+$"},
            }
        },
    },
}
"""The answers of ``command_guard``, for the ``responses`` of the routes it guards."""

_setup_lock = threading.Lock()
_REFUSALS = "refused"  # the bucket of requests refused for their token


class _GuardState:
    """What one app's guard holds: its token and its buckets."""

    def __init__(self, settings: ApiSettings) -> None:
        self.token = BearerToken(settings.api_token) if settings.api_token else None
        self.limits: dict[str, RateLimit] = {
            "/target": settings.target_rate,
            "/stop": settings.stop_rate,
            "/steer": settings.steer_rate,
            "/ws/steer": settings.steer_rate,
            _REFUSALS: settings.refusal_rate,
        }
        self.default_limit = settings.target_rate
        self.limiter = RateLimiter(settings.monotonic)


def _state_of(request: HTTPConnection) -> _GuardState:
    app_state = request.app.state
    guard = getattr(app_state, "command_guard", None)
    if guard is None:
        with _setup_lock:
            guard = getattr(app_state, "command_guard", None)
            if guard is None:
                settings = getattr(app_state, "settings", None) or ApiSettings()
                guard = app_state.command_guard = _GuardState(settings)
    return guard


def _route_path(request: HTTPConnection) -> str:
    route = request.scope.get("route")
    return getattr(route, "path", None) or request.url.path


def _check_rate(guard: _GuardState, client: str, path: str) -> None:
    wait_s = guard.limiter.acquire((client, path), guard.limits.get(path, guard.default_limit))
    if wait_s > 0:
        retry_after = max(1, math.ceil(wait_s))
        what = "refused requests" if path == _REFUSALS else f"requests to {path}"
        raise HTTPException(
            status_code=429,
            detail=f"too many {what} from this client: retry in {retry_after} s",
            headers={"Retry-After": str(retry_after)},
        )


def _check_token(guard: _GuardState, presented: str | None, client: str, path: str) -> None:
    if guard.token is None or guard.token.matches(presented):
        return
    _check_rate(guard, client, _REFUSALS)  # 429, silently, past the refusal budget
    # Say what was wrong, never what was sent: the presented value may be a real token.
    reason = "no bearer token" if presented is None else "wrong bearer token"
    logger.warning("refused POST %s from %s: %s", path, client, reason)
    raise HTTPException(
        status_code=401,
        detail=f"{reason}: send 'Authorization: Bearer <token>'",
        headers={"WWW-Authenticate": "Bearer"},
    )


def command_guard(
    request: Request,
    _credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer_scheme)],
) -> None:
    """Let ``request`` through, or raise 401 (bad token) or 429 (over its client's rate)."""
    guard = _state_of(request)
    client = request.client.host if request.client is not None else "unknown"
    path = _route_path(request)
    _check_token(guard, bearer_of(request.headers.get("authorization")), client, path)
    _check_rate(guard, client, path)


def admit_connection(connection: HTTPConnection) -> None:
    """The guard's token check for a WebSocket handshake (its ``Authorization`` header):
    raises the same 401 HTTPException (or 429 past the refusal budget) as a POST would get."""
    guard = _state_of(connection)
    client = connection.client.host if connection.client is not None else "unknown"
    presented = bearer_of(connection.headers.get("authorization"))
    _check_token(guard, presented, client, _route_path(connection))


def frame_wait_s(connection: HTTPConnection) -> float:
    """Take one command from the budget of ``connection``'s client and route (a WebSocket
    frame is a command as a POST is): 0.0 if within it, else the seconds until it would be."""
    guard = _state_of(connection)
    client = connection.client.host if connection.client is not None else "unknown"
    path = _route_path(connection)
    return guard.limiter.acquire((client, path), guard.limits.get(path, guard.default_limit))
