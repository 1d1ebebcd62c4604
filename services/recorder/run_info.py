"""What every recording says about the run that made it: MCAP metadata and attachments.

Pure: the caller passes the command line and the version, so tests can pin both. Metadata
values are strings (MCAP's format); structured values are compact JSON.
"""

from __future__ import annotations

import json
from collections.abc import Sequence

from robot_sim.model import URDF_PATH
from schemas.messages import CONTRACT_VERSION, JOINT_NAMES
from services.common.mcap_log import Attachment
from services.navigator.robot_params import robot_navigator_params

RUN_METADATA = "railstep.run"
ROBOT_METADATA = "railstep.robot"
URDF_ATTACHMENT = "robot.urdf"
URDF_MEDIA_TYPE = "application/xml"


def _json(value: object) -> str:
    return json.dumps(value, separators=(",", ":"))


def run_metadata(argv: Sequence[str], version: str) -> dict[str, dict[str, str]]:
    """Two metadata records: the run (railstep version, the command and its arguments, the
    message contract's version) and the robot (joint names in command order, p_FC and theta_FB
    of the canonical stance in m and rad, the landing area of the left foot in the right foot's
    frame in m, m, rad, and the sole size in m)."""
    params = robot_navigator_params()
    area = params.landing_area
    return {
        RUN_METADATA: {
            "railstep_version": version,
            "command": _json(list(argv)),
            "contract_version": str(CONTRACT_VERSION),
        },
        ROBOT_METADATA: {
            "joint_names": _json(list(JOINT_NAMES)),
            "p_fc": _json(list(params.p_fc)),
            "theta_fb": _json(params.theta_fb),
            "landing_area": _json({"x": area.x, "y": area.y, "theta": area.theta}),
            "foot": _json({"length": params.foot.length, "width": params.foot.width}),
        },
    }


def run_attachments() -> list[Attachment]:
    """The robot's URDF, so a recording can be drawn without the source tree."""
    return [Attachment(URDF_ATTACHMENT, URDF_MEDIA_TYPE, URDF_PATH.read_bytes())]
