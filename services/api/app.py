"""``create_app(bus, settings)``: the FastAPI application, a Zenoh participant through ``bus``.

Handlers are plain ``def``s: FastAPI runs them in its thread pool, so a publish that blocks
(targets and stops use zenoh's blocking congestion control) never stalls the event loop.
"""

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import APIRouter, Depends, FastAPI, HTTPException
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from schemas import ROBOT_VIEW_KEY, STOP_KEY, TARGET_KEY, StopCommand, Target
from schemas.keys import LATCHED_KEYS, NAVIGATOR_SERVICE
from services.api.docs_ui import install_offline_docs
from services.api.errors import (
    StrictJSONRoute,
    unexpected_error_handler,
    validation_error_handler,
)
from services.api.guard import GUARD_RESPONSES, command_guard
from services.api.limits import BodySizeLimit
from services.api.models import (
    ErrorReport,
    HealthReport,
    PlanReport,
    StateReport,
    StopAccepted,
    TargetRequest,
    ValidationReport,
    WorldTarget,
)
from services.api.monitor import monitor_router
from services.api.origin import RequestPolicy
from services.api.settings import SERVICE_NAME, ApiSettings
from services.api.state import (
    WATCHED_KEYS,
    StateCache,
    arrived,
    command_to_resume,
    mode_of,
)
from services.api.steering import steer_router
from services.common.bus import Bus, Subscription
from services.common.cli import railstep_version
from services.common.errors import BusError
from services.common.targets import TargetRefused, world_target
from services.navigator.robot_params import robot_navigator_params

logger = logging.getLogger("railstep.api")

_ERRORS_422 = {422: {"model": ValidationReport, "description": "invalid request"}}
_ERROR_413 = {413: {"model": ErrorReport, "description": "body over the size limit"}}
_ERROR_415 = {415: {"model": ErrorReport, "description": "a body that is not application/json"}}
_ERROR_503 = {503: {"model": ErrorReport, "description": "the bus is unavailable"}}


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


def create_app(bus: Bus, settings: ApiSettings | None = None) -> FastAPI:
    """The api over ``bus``; subscriptions live from startup to shutdown of the server.

    The bus is the caller's: it is neither opened nor closed here, and the api's own
    liveliness token is the process shell's to declare.
    """
    settings = settings if settings is not None else ApiSettings()
    cache = StateCache(settings.monotonic)
    # The canonical stance 'arrived' compares with, until the navigator publishes its own.
    navigator_params = robot_navigator_params()
    default_offsets = (navigator_params.p_fc, navigator_params.theta_fb)

    @asynccontextmanager
    async def lifespan(_app: FastAPI) -> AsyncIterator[None]:
        # Only the newest robot state is reported: a busy api skips states, never queues them.
        subscriptions: list[Subscription] = [
            bus.subscribe(key, cache.on_message, latest_only=key == ROBOT_VIEW_KEY)
            for key in WATCHED_KEYS
        ]
        subscriptions.append(bus.watch_liveliness(on_liveliness))
        # What a restarting robot reads to respawn where it was (schemas.keys.LATCHED_KEYS).
        subscriptions.extend(bus.latch(key) for key in LATCHED_KEYS)
        try:
            yield
        finally:
            for subscription in subscriptions:
                subscription.close()

    app = FastAPI(
        title="railstep api",
        summary="Steer the simulated humanoid: a stick, pose targets, stop, state, plan, health.",
        version=railstep_version(),
        lifespan=lifespan,
        docs_url=None,  # served from local files: install_offline_docs
        redoc_url=None,
    )
    install_offline_docs(app)
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)
    # Added last, so outermost: a foreign Host or Origin is refused before anything is read.
    app.add_middleware(
        RequestPolicy,
        allowed_hosts=settings.allowed_hosts,
        allowed_origins=settings.allowed_origins,
    )
    app.add_exception_handler(RequestValidationError, validation_error_handler)
    app.add_exception_handler(Exception, unexpected_error_handler)
    app.state.cache = cache
    app.state.settings = settings

    commands = APIRouter(
        route_class=StrictJSONRoute,
        dependencies=[Depends(command_guard)],
        responses=GUARD_RESPONSES,
    )

    def on_liveliness(service: str, alive: bool) -> None:
        # A navigator that (re)starts knows no goal: tell it the one the walk was going to,
        # so a crash of the navigator costs a pause, not the operator's command.
        if service != NAVIGATOR_SERVICE or not alive:
            return
        command = command_to_resume(cache.snapshot(), settings.clock(), settings.monotonic())
        if command is None:
            return
        try:
            if isinstance(command, Target):
                bus.publish(TARGET_KEY, command)
                cache.accept_target(command)
            else:
                bus.publish(STOP_KEY, command)
                cache.clear_target()
        except BusError as error:
            logger.error("cannot resume the navigator: %s", error)
            return
        logger.warning("navigator (re)started: resumed with %s", command)

    def publish(key: str, message: Target | StopCommand) -> None:
        try:
            bus.publish(key, message)
        except BusError as error:
            logger.error("cannot publish on %s: %s", key, error)
            raise HTTPException(status_code=503, detail=f"bus unavailable: {error}") from error

    @commands.post(
        "/target",
        status_code=202,
        response_model=WorldTarget,
        responses={
            409: {"model": ErrorReport, "description": "no robot state for a robot-frame target"},
            **_ERRORS_422,
            **_ERROR_413,
            **_ERROR_415,
            **_ERROR_503,
        },
    )
    def post_target(request: TargetRequest) -> WorldTarget:
        """Send the robot towards a pose; answers with the target in world coordinates."""
        x, y, theta = world_target_or_error(request, cache, settings)
        target = Target(t=settings.clock(), x=x, y=y, theta=theta, frame="world", source="api")
        publish(TARGET_KEY, target)
        cache.accept_target(target)
        logger.info("target (%.3f, %.3f, %.3f) accepted", x, y, theta)
        return WorldTarget(**target.model_dump())

    @commands.post(
        "/stop",
        status_code=202,
        response_model=StopAccepted,
        responses={**_ERROR_413, **_ERROR_415, **_ERROR_503},
    )
    def post_stop() -> StopAccepted:
        """Stop: the robot finishes its step and stands in the canonical stance where it is."""
        stop = StopCommand(t=settings.clock(), source=SERVICE_NAME, reason="POST /stop")
        publish(STOP_KEY, stop)
        cache.clear_target()
        logger.info("stop requested")
        return StopAccepted(**stop.model_dump())

    app.include_router(commands)
    app.include_router(steer_router(bus, cache, settings))

    def services_alive() -> dict[str, bool]:
        alive = bus.alive_services()
        return {name: name in alive for name in settings.expected_services}

    @app.get("/state", response_model=StateReport)
    def get_state() -> StateReport:
        """What the api last heard: mode, target, desired COM, measured feet and base."""
        snapshot = cache.snapshot()
        now = settings.monotonic()
        state, milestone = snapshot.robot_state, snapshot.milestone
        target = snapshot.target
        mode = mode_of(snapshot, now, settings.walking_window_s)
        p_fc, theta_fb = snapshot.canonical_offsets or default_offsets
        return StateReport(
            t=settings.clock(),
            mode=mode,
            arrived=mode == "standing" and arrived(state, target, p_fc, theta_fb),
            target=WorldTarget(**target.model_dump()) if target is not None else None,
            com=milestone.com if milestone is not None else None,
            left_foot=state.left_foot if state is not None else None,
            right_foot=state.right_foot if state is not None else None,
            base=state.base if state is not None else None,
            step=state.step if state is not None else None,
            state_age_s=_age(now, snapshot.robot_state_at),
            milestone_age_s=_age(now, snapshot.milestone_at),
            services=services_alive(),
        )

    @app.get("/plan", response_model=PlanReport)
    def get_plan() -> PlanReport:
        """What the robot is about to do: the step being walked and the planned ones after it
        (the `railstep plan` step format), the virtual rail and the next landing area."""
        snapshot = cache.snapshot()
        plan = snapshot.plan
        if plan is None:
            return PlanReport(steps=[], rail=None, landing_area=None, command=None, age_s=None)
        return PlanReport(
            steps=[step.model_dump(exclude={"t"}) for step in plan.steps],
            rail=plan.rail,
            landing_area=plan.landing_area,
            command=plan.command,
            age_s=_age(settings.monotonic(), snapshot.plan_at),
        )

    app.include_router(monitor_router(bus, get_state))

    @app.get(
        "/health",
        response_model=HealthReport,
        responses={503: {"model": HealthReport, "description": "expected services missing"}},
    )
    def get_health() -> JSONResponse:
        """200 when every expected service's liveliness token is seen, else 503 naming them."""
        services = services_alive()
        missing = [name for name, alive in services.items() if not alive]
        report = HealthReport(
            status="degraded" if missing else "ok",
            missing=missing,
            detail=f"missing services: {', '.join(missing)}" if missing else "all services up",
            services=services,
        )
        return JSONResponse(status_code=503 if missing else 200, content=report.model_dump())

    return app


def _age(now: float, received: float | None) -> float | None:
    return None if received is None else max(0.0, now - received)
