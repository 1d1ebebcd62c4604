"""The robot process (`railstep robot`, `python -m services.robot`).

- `services.robot.core`: `RobotCore`, the pure core (backend stepping, watchdog, messages).
- `services.robot.service`: `add_arguments(parser)`, `run(args) -> int`: the process shell.
"""
