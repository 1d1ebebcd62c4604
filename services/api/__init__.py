"""The REST control endpoint: ``railstep api`` (or ``python -m services.api``).

A Zenoh participant like the other services: it publishes sticks, targets and stop commands
and reads the robot's state and the navigator's milestones and plan; it holds no robot logic.
The app is built by ``create_app(bus, settings)`` so that tests can hand it an
``InMemoryBus``; the process shell is ``services.api.service``. Endpoints (OpenAPI docs at
``/docs``; the WebSocket ``/ws/steer`` takes the same stick frames, up to 50 Hz)::

    curl -X POST localhost:8000/steer -H 'content-type: application/json' \
         -d '{"x": 1.0, "y": 0.0, "yaw": 0.0}'   # 202; walk on while re-sent (< 0.5 s apart)
    curl -X POST localhost:8000/target -H 'content-type: application/json' \\
         -d '{"x": 1.0, "y": 0.5, "theta": 0.0, "frame": "world"}'     # 202, world target
    curl -X POST localhost:8000/stop                                    # 202
    curl localhost:8000/state                                           # mode, arrived, feet...
    curl localhost:8000/plan                                            # steps ahead, rail
    curl localhost:8000/health                                          # 200 or 503 + missing
"""

from services.api.app import create_app
from services.api.settings import DEFAULT_EXPECTED_SERVICES, ApiSettings

__all__ = ["DEFAULT_EXPECTED_SERVICES", "ApiSettings", "create_app"]
