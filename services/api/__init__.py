"""The REST control endpoint: ``railstep api``.

A Zenoh participant like the other services: it publishes targets and stop commands and
reads the robot's state and the navigator's milestones; it holds no robot logic. The app is
built by ``create_app(bus, settings)`` so that tests can hand it an ``InMemoryBus``; the process
shell is ``services.api.service``.
"""

from services.api.app import create_app
from services.api.settings import DEFAULT_EXPECTED_SERVICES, ApiSettings

__all__ = ["DEFAULT_EXPECTED_SERVICES", "ApiSettings", "create_app"]
