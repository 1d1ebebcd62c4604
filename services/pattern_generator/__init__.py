"""Walking pattern generator: footstep milestones in, task-space targets every 5 ms out.

Pure core (no robot, no Zenoh, no clock), importable from here:

- `PatternGenerator(stance, PatternConfig())`: `.submit(footstep)`, `.tick(measured)` ->
  `PatternSample` (COM, soles, pelvis yaw, ZMP, phase, events);
- `Footstep(swing, left, right)`, `footstep_from_milestone(milestone)`;
- `preview_gains(dt, z_c, preview)`: Kajita 2003 preview-control gains (cached);
- `acceptance`: the one step-acceptance policy (`judge`, `StepAcceptance`).

With the robot: `commander.JointCommander` (pattern sample -> joint targets by the whole-body
IK), the service core `node.PatternGeneratorNode` and its Zenoh shell `service`. The offline
walker, hand-made plans, figures and `python -m services.simulation.simulate` live in
`services.simulation`.
"""

from services.pattern_generator.config import PatternConfig, PatternSample
from services.pattern_generator.footstep import (
    Footstep,
    footstep_from_milestone,
    stance_from_soles,
)
from services.pattern_generator.generator import PatternGenerator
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
