"""The HTTP request and response bodies (JSON), with units."""

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, create_model

from schemas import Milestone, PlannedLandingArea, PlannedRail

# Strict: a JSON string, bool, NaN or infinity is refused rather than coerced.
StrictFinite = Annotated[float, Field(strict=True, allow_inf_nan=False)]

Mode = Literal["unknown", "standing", "walking", "fallen"]


class TargetRequest(BaseModel):
    """A pose goal as the client sends it."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={"examples": [{"x": 1.0, "y": 0.5, "theta": 0.0, "frame": "world"}]},
    )

    x: StrictFinite = Field(description="m, forward of the body when frame is 'robot'")
    y: StrictFinite = Field(description="m, left of the body when frame is 'robot'")
    theta: StrictFinite = Field(default=0.0, description="rad, wrapped to (-pi, pi]")
    frame: Literal["world", "robot"] = Field(
        default="world",
        description="'robot': relative to the measured body pose (base x, y, yaw) now",
    )


StickAxis = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=-1.0, le=1.0)]


class SteerRequest(BaseModel):
    """A stick as the client sends it (POST /steer, or a frame of /ws/steer): each axis the
    fraction, in [-1, 1], of the largest displacement per step the landing area allows; body
    frame. All zeros stops; so does no stick for STEER_TIMEOUT_S (0.5 s)."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={"examples": [{"x": 1.0, "y": 0.0, "yaw": 0.25}]},
    )

    x: StickAxis = Field(description="forward COM displacement, fraction of the largest")
    y: StickAxis = Field(description="leftward COM displacement, fraction of the largest")
    yaw: StickAxis = Field(description="counter-clockwise body turn, fraction of the largest")


class SteerAccepted(BaseModel):
    """A stick as published on railstep/steer."""

    t: float = Field(description="s, api clock")
    x: float = Field(description="fraction in [-1, 1]")
    y: float = Field(description="fraction in [-1, 1]")
    yaw: float = Field(description="fraction in [-1, 1]")
    source: str


class WorldTarget(BaseModel):
    """A target as accepted: always in world coordinates."""

    t: float = Field(description="s, api clock when it was accepted")
    x: float = Field(description="m")
    y: float = Field(description="m")
    theta: float = Field(description="rad, in (-pi, pi]")
    frame: Literal["world"] = "world"
    source: str = Field(description="who sent it: 'api', 'operator', ...")


class StopAccepted(BaseModel):
    """A stop command as published."""

    t: float = Field(description="s, api clock")
    source: str
    reason: str


class ServicesReport(BaseModel):
    """Liveliness of the expected services."""

    services: dict[str, bool] = Field(description="name -> liveliness token seen")


class StateReport(ServicesReport):
    """What the api knows of the robot, from the bus."""

    t: float = Field(description="s, api clock when this report was made")
    mode: Mode = Field(
        description="'fallen', 'walking' or 'standing' (standing: no step in progress and the "
        "robot settled, its base over the feet's midpoint and at rest); 'unknown' before any "
        "robot state or milestone is heard"
    )
    arrived: bool = Field(
        description="standing in the canonical stance of the target, within 1 cm and 2 deg; "
        "false with no target"
    )
    target: WorldTarget | None = Field(description="last target, world frame; null after a stop")
    com: tuple[float, float, float] | None = Field(
        description="desired COM [x m, y m, heading rad] of the last milestone"
    )
    left_foot: tuple[float, float, float, float] | None = Field(
        description="measured left sole [x, y, z m, yaw rad]"
    )
    right_foot: tuple[float, float, float, float] | None = Field(
        description="measured right sole [x, y, z m, yaw rad]"
    )
    base: tuple[float, float, float, float, float, float] | None = Field(
        description="measured floating base [x, y, z m, roll, pitch, yaw rad]"
    )
    step: int | None = Field(description="index of the step being walked (robot state)")
    state_age_s: float | None = Field(description="s since the last robot state arrived")
    milestone_age_s: float | None = Field(description="s since the last milestone arrived")


class HealthReport(ServicesReport):
    """/health: every expected service alive, or which are missing."""

    status: Literal["ok", "degraded"]
    missing: list[str] = Field(description="expected services with no liveliness token")
    detail: str


class ErrorItem(BaseModel):
    """One problem with a request (FastAPI's validation-error item, made JSON-safe)."""

    type: str
    loc: list[str | int]
    msg: str
    input: object | None = None


class ValidationReport(BaseModel):
    """422: every problem found, and a one-line summary."""

    detail: list[ErrorItem]
    message: str


class ErrorReport(BaseModel):
    """Any other error: what went wrong, in one sentence."""

    detail: str


PlanStep = create_model(
    "PlanStep",
    __doc__="One step in the `railstep plan` format: a Milestone without its stamp (world "
    "frame, m and rad).",
    **{
        name: (info.annotation, info)
        for name, info in Milestone.model_fields.items()
        if name != "t"
    },
)


class PlanReport(BaseModel):
    """GET /plan: the step being walked and the planned ones after it, the virtual rail and the
    landing area of the next step, as the navigator last published them."""

    steps: list[PlanStep] = Field(description="empty when standing with nothing to do")  # type: ignore[valid-type]
    rail: PlannedRail | None = Field(description="virtual rail of the next step")
    landing_area: PlannedLandingArea | None = Field(description="landing box of the next step")
    command: Literal["target", "steer", "stop"] | None = Field(
        description="what drives the plan; null before any"
    )
    age_s: float | None = Field(description="s since the plan arrived; null: none yet")
