"""Walking pattern generator: footstep milestones in, task-space targets every 5 ms out.

Pure core (no robot, no Zenoh, no clock), importable from here:

- `PatternGenerator(stance, PatternConfig())`: `.submit(footstep)`, `.tick(measured)` ->
  `PatternSample` (COM, soles, pelvis yaw, ZMP, phase, events);
- `Footstep(swing, left, right)`, `footstep_from_milestone(milestone)`;
- `preview_gains(dt, z_c, preview)`: Kajita 2003 preview-control gains (cached);
- `plans`: hand-made footstep plans.

With the robot: `services.pattern_generator.walk` (`walk`, `JointCommander`), the service core
`services.pattern_generator.node`, its Zenoh shell `services.pattern_generator.service`, and
`services.pattern_generator.simulate` (walk without Zenoh, CLI-style add_arguments/run).
"""

from services.pattern_generator.footstep import Footstep, footstep_from_milestone
from services.pattern_generator.generator import (
    PatternConfig,
    PatternGenerator,
    PatternSample,
    stance_from_soles,
)
from services.pattern_generator.preview import PreviewAxes, preview_gains, solve_dare

__all__ = [
    "Footstep",
    "PatternConfig",
    "PatternGenerator",
    "PatternSample",
    "PreviewAxes",
    "footstep_from_milestone",
    "preview_gains",
    "solve_dare",
    "stance_from_soles",
]
