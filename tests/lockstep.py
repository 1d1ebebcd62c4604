"""The service cores in one process, passing their messages tick by tick as over Zenoh: the
robot core, the pattern generator node and the navigator node. Faults are switches: the
pattern generator down (killed; `restart_pattern_generator` brings a fresh one) or the robot's
link down (no state out, no command in; both nodes live on the far side)."""

from __future__ import annotations

from schemas import JointCommand, RobotState, StepRequest, Target
from services.navigator.node import NavigatorNode
from services.navigator.robot_params import robot_navigator_params
from services.pattern_generator.commander import TILT_GAIN
from services.pattern_generator.node import PatternGeneratorNode
from services.robot.core import TICK_S, RobotCore


class Lockstep:
    """The robot core on ``backend``, a pattern generator node and a navigator node, ticked
    together every TICK_S (5 ms) of robot time; faults are the switches ``link_up`` and
    kill/restart_pattern_generator. tilt_gain: every pattern generator node's (see
    JointCommander)."""

    def __init__(  # type: ignore[no-untyped-def]
        self, backend, lookahead: int = 0, tilt_gain: float = TILT_GAIN
    ) -> None:
        self.core = RobotCore(backend)
        self.nav = NavigatorNode(robot_navigator_params())
        self.lookahead = lookahead  # the pattern generator's (a backend with a command lag)
        self.tilt_gain = tilt_gain  # its roll feedback's (JointCommander)
        self.pgn: PatternGeneratorNode | None = self._pattern_generator()
        self.link_up = True
        self.command: JointCommand | None = None
        self.states: list[RobotState] = []
        self.requests: list[StepRequest] = []
        self.refused = 0  # milestones the pattern generator did not take

    @property
    def t(self) -> float:
        """The robot's time (s)."""
        return self.core.t

    def send_target(self, target: Target) -> None:
        """Hand ``target`` to the navigator; the milestones it answers go to the pattern
        generator."""
        self._deliver(self.nav.on_target(target))

    def kill_pattern_generator(self) -> None:
        """The pattern generator dies: no node, no command in flight."""
        self.pgn, self.command = None, None

    def restart_pattern_generator(self) -> None:
        """A fresh pattern generator node, knowing nothing of the walk so far."""
        self.pgn = self._pattern_generator()

    def _pattern_generator(self) -> PatternGeneratorNode:
        return PatternGeneratorNode(lookahead=self.lookahead, tilt_gain=self.tilt_gain)

    def tick(self) -> RobotState:
        """One robot tick (TICK_S): the last command in, the state out to both nodes (unless
        the link is down); the state."""
        state = self.core.tick(self.command if self.link_up else None).robot_state
        self.command = None
        self.states.append(state)
        if not self.link_up:
            return state
        self.nav.on_robot_state(state)
        if self.pgn is not None:
            for out in self.pgn.on_robot_state(state):
                if isinstance(out, JointCommand):
                    self.command = out
                else:
                    self.requests.append(out)
                    self._deliver(self.nav.on_step_request(out))
        return state

    def run(self, seconds: float) -> RobotState:
        """Tick for `seconds` of robot time or until the robot falls; the last state."""
        state = self.states[-1] if self.states else self.tick()
        for _ in range(round(seconds / TICK_S)):
            state = self.tick()
            if state.fallen:
                break
        return state

    def _deliver(self, milestones) -> None:  # type: ignore[no-untyped-def]
        for milestone in milestones:
            if self.pgn is None or not self.pgn.on_milestone(milestone):
                self.refused += 1
