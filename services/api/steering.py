"""The api's stick: ``POST /steer`` and the ``/ws/steer`` stream, both onto railstep/steer.

A stick is each axis's fraction, in [-1, 1], of the largest displacement per step (body frame,
see ``schemas.Steer``); the navigator turns it into a target at every step. Both routes go
through the command guard (token, per-client rate: ``ApiSettings.steer_rate``, for streams of up
to STEER_MAX_RATE_HZ). A WebSocket that steered and then closes, or drops, stops the robot: a
StopCommand on railstep/stop, as POST /stop sends.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
from collections.abc import Callable
from typing import Any

from fastapi import APIRouter, Depends, HTTPException, WebSocket, WebSocketDisconnect
from pydantic import ValidationError

from schemas import STEER_KEY, STOP_KEY, Steer, StopCommand
from services.api.errors import StrictJSONRoute, describe_error, parse_json_strict, summarize
from services.api.guard import GUARD_RESPONSES, admit_connection, command_guard, frame_wait_s
from services.api.models import ErrorReport, SteerAccepted, SteerRequest, ValidationReport
from services.api.settings import SERVICE_NAME, ApiSettings
from services.api.state import StateCache
from services.common.bus import Bus
from services.common.errors import BusError

logger = logging.getLogger("railstep.api")

# WebSocket close codes (RFC 6455): policy violation (bad token), internal error (no bus).
CLOSE_POLICY = 1008
CLOSE_INTERNAL = 1011
MAX_FRAME_CHARS = 4096  # a stick is ~40 characters: anything longer is not one


def steer_message(request: SteerRequest, settings: ApiSettings) -> Steer:
    """The Steer the api publishes for ``request``, stamped with the api clock."""
    return Steer(t=settings.clock(), x=request.x, y=request.y, yaw=request.yaw, source=SERVICE_NAME)


def frame_error(problems: list[dict[str, Any]]) -> str:
    """The error frame /ws/steer answers a bad frame with: the 422 body of POST /steer."""
    return json.dumps({"type": "error", "detail": problems, "message": summarize(problems)})


def parse_frame(text: str | None) -> SteerRequest | list[dict[str, Any]]:
    """A text frame as a stick, or the problems with it (as a 422 would list them)."""
    if text is None:
        return [{"type": "frame", "loc": [], "msg": "send sticks as JSON text frames"}]
    if len(text) > MAX_FRAME_CHARS:
        return [{"type": "frame", "loc": [], "msg": f"frame over {MAX_FRAME_CHARS} characters"}]
    try:
        return SteerRequest.model_validate(parse_json_strict(text.encode("utf-8", "replace")))
    except json.JSONDecodeError as error:
        return [{"type": "json_invalid", "loc": [], "msg": f"invalid JSON: {error.msg}"}]
    except ValidationError as error:
        return [describe_error(dict(e)) for e in error.errors(include_url=False)]


def steer_router(bus: Bus, cache: StateCache, settings: ApiSettings) -> APIRouter:
    """POST /steer and /ws/steer over ``bus``; accepted sticks are noted in ``cache``."""
    router = APIRouter()
    commands = APIRouter(
        route_class=StrictJSONRoute,
        dependencies=[Depends(command_guard)],
        responses=GUARD_RESPONSES,
    )

    def publish_steer(steer: Steer) -> None:
        bus.publish(STEER_KEY, steer)
        cache.on_message(STEER_KEY, steer)  # /state drops a pose target a stick overrides

    def publish_stop(reason: str) -> StopCommand:
        stop = StopCommand(t=settings.clock(), source=SERVICE_NAME, reason=reason)
        bus.publish(STOP_KEY, stop)
        cache.clear_target()
        return stop

    @commands.post(
        "/steer",
        status_code=202,
        response_model=SteerAccepted,
        responses={
            422: {"model": ValidationReport, "description": "invalid stick"},
            413: {"model": ErrorReport, "description": "body over the size limit"},
            415: {"model": ErrorReport, "description": "a body that is not application/json"},
            503: {"model": ErrorReport, "description": "the bus is unavailable"},
        },
    )
    def post_steer(request: SteerRequest) -> SteerAccepted:
        """Steer with a stick: walk where it points, step after step, as long as it is sent
        (at least every 0.5 s); all zeros, or silence, stops."""
        steer = steer_message(request, settings)
        try:
            publish_steer(steer)
        except BusError as error:
            logger.error("cannot publish on %s: %s", STEER_KEY, error)
            raise HTTPException(status_code=503, detail=f"bus unavailable: {error}") from error
        return SteerAccepted(**steer.model_dump())

    router.include_router(commands)

    @router.websocket("/ws/steer")
    async def steer_stream(websocket: WebSocket) -> None:
        """JSON text frames {"x", "y", "yaw"}, up to 50 a second; each answered only if bad
        (an error frame). Closing the socket after steering stops the robot."""
        try:
            admit_connection(websocket)
        except HTTPException as refused:
            await websocket.close(code=CLOSE_POLICY, reason=str(refused.detail)[:120])
            return
        await websocket.accept()
        steered: list[bool] = []
        try:
            await _serve(websocket, publish_steer, settings, steered)
        finally:
            if steered:
                with contextlib.suppress(BusError):
                    await asyncio.to_thread(publish_stop, "/ws/steer closed")
                    logger.info("steering stream closed: stop published")

    return router


async def _serve(
    websocket: WebSocket,
    publish: Callable[[Steer], None],
    settings: ApiSettings,
    steered: list[bool],
) -> None:
    """Read frames until the client goes; ``steered`` gets an entry once a stick is published."""
    while True:
        try:
            message = await websocket.receive()
        except (WebSocketDisconnect, RuntimeError):
            return
        if message["type"] == "websocket.disconnect":
            return
        parsed = parse_frame(message.get("text"))
        if isinstance(parsed, list):
            await _send(websocket, frame_error(parsed))
            continue
        wait_s = frame_wait_s(websocket)
        if wait_s > 0:
            retry = max(1, math.ceil(wait_s))
            detail = f"too many sticks from this client: over the rate, retry in {retry} s"
            await _send(websocket, frame_error([{"type": "rate", "loc": [], "msg": detail}]))
            continue
        try:
            publish(steer_message(parsed, settings))
        except BusError as error:
            logger.error("cannot publish on %s: %s", STEER_KEY, error)
            await _send(websocket, frame_error([{"type": "bus", "loc": [], "msg": str(error)}]))
            await websocket.close(code=CLOSE_INTERNAL)
            return
        if not steered:
            steered.append(True)


async def _send(websocket: WebSocket, text: str) -> None:
    with contextlib.suppress(Exception):  # a client gone mid-answer is the loop's to notice
        await websocket.send_text(text)
