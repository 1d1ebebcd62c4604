"""One frame of the stream (the /state report, the scene, the log lines) and the page's
configuration (sole size, operator keys and step sizes), as JSON text."""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

from pydantic import BaseModel

from services.api.monitor.scene import MonitorHistory, build_scene, log_lines
from services.common import key_bindings as keys
from services.navigator.params import FootShape, NavigatorParams

# The humanoid's sole when the parameters name none (robot_sim's is 0.1 x 0.065 m).
DEFAULT_FOOT = FootShape(0.1, 0.065)
RAW_MILESTONES = 5  # the latest milestones sent as they came


class FrameBuilder:
    """Builds frames from the api's /state handler and the monitor's history."""

    def __init__(
        self, history: MonitorHistory, state: Callable[[], BaseModel], params: NavigatorParams
    ) -> None:
        self.history = history
        self.state = state
        self.params = params
        self.foot = params.foot if params.foot is not None else DEFAULT_FOOT
        self.seq = 0

    def frame(self) -> dict[str, Any]:
        """One monitor frame: the /state report, the scene (world frame, m and rad), logs;
        numbered."""
        report = self.state().model_dump(mode="json")
        history = self.history.snapshot()
        self.seq += 1
        return {
            "type": "frame",
            "seq": self.seq,
            "state": report,
            "scene": build_scene(history, report, self.params, self.foot),
            # The raw messages behind the drawing, for other clients of the stream.
            "milestones": [m.model_dump(mode="json") for m in history.milestones[-RAW_MILESTONES:]],
            "logs": log_lines(history),
        }

    def frame_text(self) -> str:
        # allow_nan=False: every message is finite by schema; a NaN here is a bug to see.
        """`frame` as compact JSON text, as sent on /ws."""
        return json.dumps(self.frame(), separators=(",", ":"), allow_nan=False)


def page_config(params: NavigatorParams, rate_hz: float) -> dict[str, Any]:
    """What the page needs once: sizes to draw and the terminal operator's keys and steps."""
    foot = params.foot if params.foot is not None else DEFAULT_FOOT
    area = params.landing_area
    return {
        "rate_hz": rate_hz,
        "foot": {"length": foot.length, "width": foot.width},
        "p_fc": list(params.p_fc),
        "theta_fb": params.theta_fb,
        "landing_area": None
        if area is None
        else {"x": list(area.x), "y": list(area.y), "theta": list(area.theta)},
        "keys": {token: command.value for token, command in keys.KEYMAP.items()},
        "moves": {command.value: list(move) for command, move in keys.MOVES.items()},
        "linear_step_increment_m": keys.LINEAR_STEP_INCREMENT_M,
        "angular_step_increment_rad": keys.ANGULAR_STEP_INCREMENT_RAD,
        "min_step_level": keys.MIN_STEP_LEVEL,
        "max_step_level": keys.MAX_STEP_LEVEL,
        "default_step_level": keys.DEFAULT_STEP_LEVEL,
        "max_lead_m": keys.MAX_LEAD_M,
        "stale_state_s": keys.STALE_STATE_S,
    }
