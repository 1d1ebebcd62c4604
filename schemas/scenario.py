"""The scenario file of `railstep plan` and `railstep simulate` (a file format, not a message)."""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

# Every number of a scenario (m or rad) lies within +-COORDINATE_LIMIT: far beyond any walk, and
# small enough that world coordinates keep sub-micrometre resolution (ulp(1e9) = 1.2e-7 m) and
# no product or difference of them overflows. The navigator refuses the same for live input.
COORDINATE_LIMIT = 1e9
Number = Annotated[
    float,
    Field(strict=True, allow_inf_nan=False, ge=-COORDINATE_LIMIT, le=COORDINATE_LIMIT),
]
PoseList = tuple[Number, Number, Number]  # x (m), y (m), theta (rad)
Range = tuple[Number, Number]  # lower, upper


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, frozen=True)


class LandingAreaSpec(_Strict):
    """Box of feasible left-foot poses in the right foot's frame: x, y (m), theta (rad)."""

    x: Range
    y: Range
    theta: Range


class FootSpec(_Strict):
    """The sole rectangle the overlap test uses: length along the foot's x, width along y (m)."""

    length: Number = Field(gt=0.0)  # m
    width: Number = Field(gt=0.0)  # m


class ScenarioParams(_Strict):
    """Navigator parameters; `None` for p_fc / landing_area / foot means "the robot's own" where
    the command knows a robot (`simulate`); `plan` needs p_fc and treats a null area as
    unbounded."""

    p_fc: tuple[Number, Number] | None = None
    theta_fb: Number = 0.0
    landing_area: LandingAreaSpec | None = None
    foot: FootSpec | None = None


class InitialStance(_Strict):
    """The feet the walk starts from: left and right sole poses in the world frame, x, y (m),
    theta (rad)."""

    left: PoseList
    right: PoseList


class Scenario(_Strict):
    """`targets[k]` is the target COM pose at step i = k + 1; after the list the last is held."""

    params: ScenarioParams
    initial: InitialStance
    targets: list[PoseList] = Field(min_length=1)
    steps: int = Field(strict=True, ge=1, le=100_000)
