"""The monitor's routes: the page at ``/``, its assets, and the ``/ws`` state stream.

Thin: frames are ``FrameBuilder.frame_text`` of the /state report and the monitor's history, and
the page sends every command through POST /target and POST /stop like any other client.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from importlib import resources
from typing import Any

from fastapi import APIRouter, FastAPI, HTTPException, WebSocket
from fastapi.responses import HTMLResponse, Response
from pydantic import BaseModel

from schemas import LOG_KEY_EXPR, MILESTONE_KEY, PLAN_KEY, ROBOT_VIEW_KEY
from services.api.monitor.frame import FrameBuilder, page_config
from services.api.monitor.scene import MonitorHistory
from services.api.monitor.stream import Broadcaster
from services.common.bus import Bus, Subscription
from services.navigator.params import NavigatorParams

MONITOR_KEYS: tuple[str, ...] = (ROBOT_VIEW_KEY, MILESTONE_KEY, PLAN_KEY, LOG_KEY_EXPR)
DEFAULT_RATE_HZ = 30.0  # the issue asks >= 20 updates/s; 30 leaves room for a late tick
DEFAULT_SEND_TIMEOUT_S = 2.0  # a client whose socket takes longer than this is dropped
CLOSE_TIMEOUT_S = 1.0

# The only files served: a name is looked up here, never joined to a path.
ASSETS: dict[str, str] = {
    "monitor.js": "text/javascript; charset=utf-8",
    "monitor3d.js": "text/javascript; charset=utf-8",
    "gamepad.js": "text/javascript; charset=utf-8",
    "monitor.css": "text/css; charset=utf-8",
}


def _static(name: str) -> bytes:
    try:
        return resources.files("services.api.monitor").joinpath("static", name).read_bytes()
    except FileNotFoundError:  # an install without the package data
        raise HTTPException(
            status_code=500,
            detail=f"the monitor's {name} is not installed: services/api/monitor/static/ is "
            "missing from the package (package-data)",
        ) from None


def monitor_router(
    bus: Bus,
    state: Callable[[], BaseModel],
    params: NavigatorParams | None = None,
    rate_hz: float = DEFAULT_RATE_HZ,
    send_timeout_s: float = DEFAULT_SEND_TIMEOUT_S,
) -> APIRouter:
    """The monitor over ``bus``; ``state`` is the api's GET /state handler, so that every
    frame carries exactly what /state would answer."""
    if params is None:
        from services.navigator.robot_params import robot_navigator_params

        params = robot_navigator_params()
    history = MonitorHistory()
    builder = FrameBuilder(history, state, params)

    async def build() -> str:
        # /state reads the bus's liveliness under a lock: off the event loop.
        return await asyncio.to_thread(builder.frame_text)

    broadcaster = Broadcaster(build, rate_hz, send_timeout_s)
    hello = json.dumps({"type": "hello", "config": page_config(params, rate_hz)})

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        app.state.monitor = broadcaster  # for tests and debugging: clients, frames built
        subscriptions: list[Subscription] = [
            # the newest robot state is enough for the scene and the path (a busy api keeps
            # its points further apart than PATH_SPACING_M)
            bus.subscribe(key, history.on_message, latest_only=key == ROBOT_VIEW_KEY)
            for key in MONITOR_KEYS
        ]
        broadcaster.start()
        try:
            yield
        finally:
            await broadcaster.stop()
            for subscription in subscriptions:
                subscription.close()

    router = APIRouter(lifespan=lifespan)

    @router.get("/", response_class=HTMLResponse, include_in_schema=False)
    def page() -> HTMLResponse:
        """The operator's monitor: a live top view of the robot, its plan and the target."""
        return HTMLResponse(_static("index.html"), headers={"cache-control": "no-cache"})

    @router.get("/monitor/{name}", include_in_schema=False)
    def asset(name: str) -> Response:
        media_type = ASSETS.get(name)
        if media_type is None:
            raise HTTPException(status_code=404, detail=f"no monitor asset {name!r}")
        return Response(_static(name), media_type=media_type, headers={"cache-control": "no-cache"})

    @router.get("/monitor-frame", include_in_schema=False)
    def one_frame() -> Response:
        """One frame of the stream, for a look with curl."""
        return Response(builder.frame_text(), media_type="application/json")

    @router.websocket("/ws")
    async def stream(websocket: WebSocket) -> None:
        """JSON frames: a 'hello' with the page's configuration, then 'frame's at rate_hz."""
        await websocket.accept()

        async def closed() -> None:
            while True:
                message: dict[str, Any] = await websocket.receive()
                if message["type"] == "websocket.disconnect":
                    return  # anything the client says is ignored: commands go through REST

        await broadcaster.serve(websocket.send_text, closed, hello)
        with contextlib.suppress(Exception):
            await asyncio.wait_for(websocket.close(), CLOSE_TIMEOUT_S)

    return router
