"""The api's reports: ``GET /state``, ``GET /plan`` and ``GET /health``, from what the
api last heard on the bus (`services.api.state.StateCache`) and the services it sees alive."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import JSONResponse

from services.api.models import HealthReport, PlanReport, StateReport, WorldTarget
from services.api.settings import ApiSettings
from services.api.state import StateCache, arrived, mode_of
from services.common.bus import Bus
from services.navigator.robot_params import robot_navigator_params


class Reports:
    """What /state, /plan and /health answer, as plain methods (the monitor reuses `state`)."""

    def __init__(self, bus: Bus, cache: StateCache, settings: ApiSettings) -> None:
        self._bus, self._cache, self._settings = bus, cache, settings
        # The canonical stance 'arrived' compares with, until the navigator publishes its own.
        params = robot_navigator_params()
        self._default_offsets = (params.p_fc, params.theta_fb)

    def services_alive(self) -> dict[str, bool]:
        """Each expected service: whether its liveliness token is seen."""
        alive = self._bus.alive_services()
        return {name: name in alive for name in self._settings.expected_services}

    def state(self) -> StateReport:
        """What the api last heard: mode, target, desired COM, measured feet and base."""
        snapshot = self._cache.snapshot()
        now = self._settings.monotonic()
        state, milestone, target = snapshot.robot_state, snapshot.milestone, snapshot.target
        mode = mode_of(snapshot, now, self._settings.walking_window_s)
        p_fc, theta_fb = snapshot.canonical_offsets or self._default_offsets
        return StateReport(
            t=self._settings.clock(),
            mode=mode,
            arrived=mode == "standing" and arrived(state, target, p_fc, theta_fb),
            target=WorldTarget(**target.model_dump()) if target is not None else None,
            com=milestone.com if milestone is not None else None,
            left_foot=state.left_foot if state is not None else None,
            right_foot=state.right_foot if state is not None else None,
            base=state.base if state is not None else None,
            step=state.step if state is not None else None,
            state_age_s=age(now, snapshot.robot_state_at),
            milestone_age_s=age(now, snapshot.milestone_at),
            services=self.services_alive(),
        )

    def plan(self) -> PlanReport:
        """What the robot is about to do: the step being walked and the planned ones after it
        (the `railstep plan` step format), the virtual rail and the next landing area."""
        snapshot = self._cache.snapshot()
        plan = snapshot.plan
        if plan is None:
            return PlanReport(steps=[], rail=None, landing_area=None, command=None, age_s=None)
        return PlanReport(
            steps=[step.model_dump(exclude={"t"}) for step in plan.steps],
            rail=plan.rail,
            landing_area=plan.landing_area,
            command=plan.command,
            age_s=age(self._settings.monotonic(), snapshot.plan_at),
        )

    def health(self) -> JSONResponse:
        """200 when every expected service's liveliness token is seen, else 503 naming them."""
        services = self.services_alive()
        missing = [name for name, alive in services.items() if not alive]
        report = HealthReport(
            status="degraded" if missing else "ok",
            missing=missing,
            detail=f"missing services: {', '.join(missing)}" if missing else "all services up",
            services=services,
        )
        return JSONResponse(status_code=503 if missing else 200, content=report.model_dump())


def state_router(reports: Reports) -> APIRouter:
    """``GET /state`` and ``GET /plan``."""
    router = APIRouter()

    @router.get("/state", response_model=StateReport)
    def get_state() -> StateReport:
        """What the api last heard: mode, target, desired COM, measured feet and base."""
        return reports.state()

    @router.get("/plan", response_model=PlanReport)
    def get_plan() -> PlanReport:
        """What the robot is about to do: the step being walked and the planned ones after it
        (the `railstep plan` step format), the virtual rail and the next landing area."""
        return reports.plan()

    return router


def health_router(reports: Reports) -> APIRouter:
    """``GET /health``: 200 with every expected service up, else 503 naming the missing."""
    router = APIRouter()

    @router.get(
        "/health",
        response_model=HealthReport,
        responses={503: {"model": HealthReport, "description": "expected services missing"}},
    )
    def get_health() -> JSONResponse:
        """200 when every expected service's liveliness token is seen, else 503 naming them."""
        return reports.health()

    return router


def age(now: float, received: float | None) -> float | None:
    """How long ago (s) something was ``received`` at monotonic ``now``; None if never."""
    return None if received is None else max(0.0, now - received)
