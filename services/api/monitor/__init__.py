"""The operator's monitor: a live web page at ``/`` of the api, fed by the ``/ws`` stream.

``monitor_router(bus, get_state)`` is included by ``create_app``. The page (static/) is plain
HTML, JS and SVG, nothing loaded from the internet; it draws what ``scene.build_scene``
computes and sends commands through POST /target and POST /stop.
"""

from services.api.monitor.routes import monitor_router

__all__ = ["monitor_router"]
