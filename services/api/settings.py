"""What the api is configured with, independent of how it is served."""

import time
from collections.abc import Callable
from dataclasses import dataclass, field

from schemas import WORKSPACE_RADIUS_M, keys
from services.api.ratelimit import RateLimit

SERVICE_NAME = "api"

DEFAULT_EXPECTED_SERVICES: tuple[str, ...] = (
    keys.NAVIGATOR_SERVICE,
    "pattern-generator",
    "robot",
    "api",
    "recorder",
)
"""Services whose liveliness token ``railstep/alive/<name>`` /health requires."""

DEFAULT_MAX_BODY_BYTES = 64 * 1024
# A milestone with a swing foot means a step in progress for about one step period (0.5 s);
# one second of silence after it means the navigator stopped stepping.
DEFAULT_WALKING_WINDOW_S = 1.0
# Per client: a steering client re-sending its goal at 10 Hz fits in the target budget with
# room to spare; stops have a budget of their own so a target flood never blocks a stop.
DEFAULT_TARGET_RATE = RateLimit(rate_per_s=20.0, burst=40)
DEFAULT_STOP_RATE = RateLimit(rate_per_s=50.0, burst=100)
# Sticks stream at up to STEER_MAX_RATE_HZ (50 Hz); a little headroom for jitter and bursts.
DEFAULT_STEER_RATE = RateLimit(rate_per_s=60.0, burst=60)
# A client whose token is wrong retries a few times, not 20 times a second: past this budget
# it is answered 429 and no longer logged.
DEFAULT_REFUSAL_RATE = RateLimit(rate_per_s=5.0, burst=20)


@dataclass(frozen=True)
class ApiSettings:
    """Settings of one api instance.

    ``clock`` stamps published messages and /state (s, the sender clock of the contract);
    ``monotonic`` times message ages (s) and rate limits, and is never sent. ``api_token``,
    when set, is required as a bearer token on every command (kept out of the repr: it
    must not reach a log). ``allowed_hosts`` are the names accepted in ``Host`` beside the
    loopback ones, ``allowed_origins`` the browser origins that may command the api beside
    its own (``services.api.origin``).
    """

    workspace_radius_m: float = WORKSPACE_RADIUS_M
    expected_services: tuple[str, ...] = DEFAULT_EXPECTED_SERVICES
    max_body_bytes: int = DEFAULT_MAX_BODY_BYTES
    walking_window_s: float = DEFAULT_WALKING_WINDOW_S
    api_token: str | None = field(default=None, repr=False)
    target_rate: RateLimit = DEFAULT_TARGET_RATE
    stop_rate: RateLimit = DEFAULT_STOP_RATE
    steer_rate: RateLimit = DEFAULT_STEER_RATE
    refusal_rate: RateLimit = DEFAULT_REFUSAL_RATE
    allowed_hosts: tuple[str, ...] = ()
    allowed_origins: tuple[str, ...] = ()
    clock: Callable[[], float] = field(default=time.time, compare=False)
    monotonic: Callable[[], float] = field(default=time.monotonic, compare=False)

    def __post_init__(self) -> None:
        if not self.workspace_radius_m > 0 or self.workspace_radius_m == float("inf"):
            raise ValueError(
                f"workspace radius must be a positive number of m, not {self.workspace_radius_m!r}"
            )
        if self.max_body_bytes < 0:
            raise ValueError(f"max body size must be >= 0 bytes, not {self.max_body_bytes}")
        for service in self.expected_services:
            keys.check_service_name(service)
