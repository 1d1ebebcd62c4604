"""The api's pose commands: ``POST /target`` and ``POST /stop``, onto railstep/target and
railstep/stop, behind the command guard (token, per-client rate)."""

from __future__ import annotations

import logging

from fastapi import APIRouter, Depends, HTTPException
from fastapi.exceptions import RequestValidationError

from schemas import STOP_KEY, TARGET_KEY, StopCommand, Target
from services.api.errors import StrictJSONRoute
from services.api.guard import GUARD_RESPONSES, command_guard
from services.api.models import (
    ErrorReport,
    StopAccepted,
    TargetRequest,
    ValidationReport,
    WorldTarget,
)
from services.api.settings import SERVICE_NAME, ApiSettings
from services.api.state import StateCache
from services.common.bus import Bus
from services.common.errors import BusError
from services.common.targets import TargetRefused, world_target

logger = logging.getLogger("railstep.api")

ERRORS_422 = {422: {"model": ValidationReport, "description": "invalid request"}}
ERROR_413 = {413: {"model": ErrorReport, "description": "body over the size limit"}}
ERROR_415 = {415: {"model": ErrorReport, "description": "a body that is not application/json"}}
ERROR_503 = {503: {"model": ErrorReport, "description": "the bus is unavailable"}}
ERROR_409 = {409: {"model": ErrorReport, "description": "no robot state for a robot-frame target"}}


def world_target_or_error(
    request: TargetRequest, cache: StateCache, settings: ApiSettings
) -> tuple[float, float, float]:
    """The world pose (x m, y m, theta rad) of ``request``, or the HTTPException refusing it.

    409 for a robot-frame target before any robot state; 422 outside the workspace.
    """
    try:
        return world_target(request, cache.snapshot().robot_state, settings.workspace_radius_m)
    except TargetRefused as refused:
        if refused.world is None:
            raise HTTPException(
                status_code=409,
                detail="no robot state received yet on railstep/robot/state: a 'robot'-frame "
                "target is relative to the measured body pose; send a 'world'-frame target "
                "or retry once the robot publishes",
            ) from refused
        x, y, theta = refused.world
        raise RequestValidationError(
            [
                {
                    "type": "workspace",
                    "loc": ("body",),
                    "msg": refused.reason,
                    "input": {"x": x, "y": y, "theta": theta, "frame": "world"},
                }
            ]
        ) from refused


def publish_or_503(bus: Bus, key: str, message: Target | StopCommand) -> None:
    """Publish ``message`` on ``key``; a bus that refuses is a 503 for the client."""
    try:
        bus.publish(key, message)
    except BusError as error:
        logger.error("cannot publish on %s: %s", key, error)
        raise HTTPException(status_code=503, detail=f"bus unavailable: {error}") from error


def commands_router(bus: Bus, cache: StateCache, settings: ApiSettings) -> APIRouter:
    """``POST /target`` and ``POST /stop``, publishing on ``bus`` and recording in ``cache``
    what /state then reports."""
    router = APIRouter(
        route_class=StrictJSONRoute,
        dependencies=[Depends(command_guard)],
        responses=GUARD_RESPONSES,
    )

    @router.post(
        "/target",
        status_code=202,
        response_model=WorldTarget,
        responses={**ERROR_409, **ERRORS_422, **ERROR_413, **ERROR_415, **ERROR_503},
    )
    def post_target(request: TargetRequest) -> WorldTarget:
        """Send the robot towards a pose; answers with the target in world coordinates."""
        x, y, theta = world_target_or_error(request, cache, settings)
        target = Target(t=settings.clock(), x=x, y=y, theta=theta, frame="world", source="api")
        publish_or_503(bus, TARGET_KEY, target)
        cache.accept_target(target)
        logger.info("target (%.3f, %.3f, %.3f) accepted", x, y, theta)
        return WorldTarget(**target.model_dump())

    @router.post(
        "/stop",
        status_code=202,
        response_model=StopAccepted,
        responses={**ERROR_413, **ERROR_415, **ERROR_503},
    )
    def post_stop() -> StopAccepted:
        """Stop: the robot finishes its step and stands in the canonical stance where it is."""
        stop = StopCommand(t=settings.clock(), source=SERVICE_NAME, reason="POST /stop")
        publish_or_503(bus, STOP_KEY, stop)
        cache.clear_target()
        logger.info("stop requested")
        return StopAccepted(**stop.model_dump())

    return router
