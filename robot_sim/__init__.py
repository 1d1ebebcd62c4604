"""The railstep humanoid: its model, kinematics and simulated backends.

- `robot_sim.model`: geometry and mass constants, joint order (`JOINT_NAMES`), URDF generation,
  the navigator's `robot_landing_area()` and `ROBOT_P_FC`.
- `robot_sim.kinematics`: leg FK / closed-form IK, whole-body COM, `TaskSpaceTarget`,
  `whole_body_ik`, `standing_joint_angles`, `UnreachableError`.
- `robot_sim.backend`: the `RobotBackend` protocol, `Observation`; implementations in
  `robot_sim.pybullet_backend` and `robot_sim.kinematic_backend`.
- `robot_sim.registry`: `make_backend(name)`, `backend_names()`, `available_backends()`,
  `register_backend`; `BackendNotFound` lists what is installed.
"""
