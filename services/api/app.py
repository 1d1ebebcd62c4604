"""``create_app(bus, settings)``: the FastAPI application, a Zenoh participant through ``bus``.

The routes live in their own modules: pose commands (`services.api.commands`), the stick
(`services.api.steering`), the reports (`services.api.reports`) and the browser monitor
(`services.api.monitor`). Handlers are plain ``def``s: FastAPI runs them in its thread pool,
so a publish that blocks (targets and stops use zenoh's blocking congestion control) never
stalls the event loop.
"""

from collections.abc import AsyncIterator, Callable
from contextlib import AbstractAsyncContextManager, asynccontextmanager

from fastapi import FastAPI
from fastapi.exceptions import RequestValidationError

from schemas import ROBOT_VIEW_KEY
from schemas.keys import LATCHED_KEYS
from services.api.commands import commands_router
from services.api.docs_ui import install_offline_docs
from services.api.errors import unexpected_error_handler, validation_error_handler
from services.api.limits import BodySizeLimit
from services.api.monitor import monitor_router
from services.api.origin import RequestPolicy
from services.api.reports import Reports, health_router, state_router
from services.api.settings import ApiSettings
from services.api.state import WATCHED_KEYS, StateCache
from services.api.steering import steer_router
from services.common.bus import Bus, Subscription
from services.common.cli import railstep_version

Lifespan = Callable[[FastAPI], AbstractAsyncContextManager[None]]


def create_app(bus: Bus, settings: ApiSettings | None = None) -> FastAPI:
    """The api over ``bus``; subscriptions live from startup to shutdown of the server.

    The bus is the caller's: it is neither opened nor closed here, and the api's own
    liveliness token is the process shell's to declare.
    """
    settings = settings if settings is not None else ApiSettings()
    cache = StateCache(settings.monotonic)
    app = FastAPI(
        title="railstep api",
        summary="Steer the simulated humanoid: a stick, pose targets, stop, state, plan, health.",
        version=railstep_version(),
        lifespan=bus_lifespan(bus, cache),
        docs_url=None,  # served from local files: install_offline_docs
        redoc_url=None,
    )
    install_offline_docs(app)
    install_request_policies(app, settings)
    app.state.cache = cache
    app.state.settings = settings
    reports = Reports(bus, cache, settings)
    app.include_router(commands_router(bus, cache, settings))
    app.include_router(steer_router(bus, cache, settings))
    app.include_router(state_router(reports))
    app.include_router(monitor_router(bus, reports.state))
    app.include_router(health_router(reports))
    return app


def bus_lifespan(bus: Bus, cache: StateCache) -> Lifespan:
    """The server's lifespan: from startup to shutdown, ``cache`` follows WATCHED_KEYS, the
    latches hold LATCHED_KEYS (what a restarting robot or navigator reads to go on where the
    last one was) and ``bus`` watches who is alive (for /health)."""

    @asynccontextmanager
    async def lifespan(_app: FastAPI) -> AsyncIterator[None]:
        # Only the newest robot state is reported: a busy api skips states, never queues them.
        subscriptions: list[Subscription] = [
            bus.subscribe(key, cache.on_message, latest_only=key == ROBOT_VIEW_KEY)
            for key in WATCHED_KEYS
        ]
        subscriptions.extend(bus.latch(key) for key in LATCHED_KEYS)
        bus.alive_services()  # the watch starts now, not at the first /health
        try:
            yield
        finally:
            for subscription in subscriptions:
                subscription.close()

    return lifespan


def install_request_policies(app: FastAPI, settings: ApiSettings) -> None:
    """Body size limit, Host/Origin policy and the error handlers (422 and 500 bodies)."""
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)
    # Added last, so outermost: a foreign Host or Origin is refused before anything is read.
    app.add_middleware(
        RequestPolicy,
        allowed_hosts=settings.allowed_hosts,
        allowed_origins=settings.allowed_origins,
    )
    app.add_exception_handler(RequestValidationError, validation_error_handler)
    app.add_exception_handler(Exception, unexpected_error_handler)
