"""Rates (Hz) and periods (s) of every stream: the timing half of the contract.

Periods are derived from rates so the two can never disagree.
"""

# Joint commands: pattern generator -> robot.
JOINT_COMMAND_RATE_HZ = 200
JOINT_COMMAND_PERIOD_S = 1.0 / JOINT_COMMAND_RATE_HZ

# Joint states: the robot's measurements, one per tick (recorded; on the bus in blocks only).
JOINT_STATE_RATE_HZ = 200
JOINT_STATE_PERIOD_S = 1.0 / JOINT_STATE_RATE_HZ

# Robot state: the robot publishes at least this often.
ROBOT_STATE_RATE_HZ = 100
ROBOT_STATE_PERIOD_S = 1.0 / ROBOT_STATE_RATE_HZ

# The robot state's decimated view (railstep/robot/view): the api, monitor, navigator and
# operator follow the robot at this rate instead of every 5 ms tick; the pattern generator and
# the recorder keep the full stream. It is a rate of robot time at real time and slower; a
# robot paced faster (`--speed` > 1) stretches the view's period by its speed, up to
# ROBOT_VIEW_MAX_STRETCH, so that the view stays at this rate of wall time: what its consumers
# do with it (a person watching, a 50 Hz navigator loop) runs on wall time, and at 5x a view
# at 40 Hz of robot time cost them 200 wake-ups a second (`robot_view_period_s`).
ROBOT_VIEW_RATE_HZ = 40
ROBOT_VIEW_PERIOD_S = 1.0 / ROBOT_VIEW_RATE_HZ
ROBOT_VIEW_MAX_STRETCH = 10.0
# The longest robot time between two views at any pace (s): how far the latched view may lag
# the robot's last state.
ROBOT_VIEW_MAX_PERIOD_S = ROBOT_VIEW_MAX_STRETCH * ROBOT_VIEW_PERIOD_S


def robot_view_period_s(speed: float) -> float:
    """The view's period (s of robot time) for a robot paced at `speed` x real time (0: as
    fast as it can): ROBOT_VIEW_PERIOD_S at real time and slower, and unpaced (no pace to
    follow: the robot-time rule, as a replay derives it); stretched by the speed above real
    time, so 40 Hz of wall time, up to ROBOT_VIEW_MAX_PERIOD_S.

    Raises ValueError for a negative or non-finite speed."""
    if not 0.0 <= speed < float("inf"):
        raise ValueError(f"speed must be >= 0 and finite, got {speed}")
    return ROBOT_VIEW_PERIOD_S * min(max(speed, 1.0), ROBOT_VIEW_MAX_STRETCH)


# Blocks for the recorder (railstep/robot/ticks, railstep/joint/commands): the robot and the
# pattern generator publish their 200 Hz streams' copy for the recorder this many ticks at a
# time (one zenoh sample per block instead of one per tick and stream), i.e. one block per
# ROBOT_TICKS_PERIOD_S of robot time; the ticks left at shutdown go out as a shorter block.
ROBOT_TICKS_PER_BLOCK = 10
ROBOT_TICKS_PERIOD_S = ROBOT_TICKS_PER_BLOCK * JOINT_COMMAND_PERIOD_S
ROBOT_TICKS_RATE_HZ = 1.0 / ROBOT_TICKS_PERIOD_S
# Until someone listens (the recorder may come up after the robot), the blocks are held, at
# most this many (10 s of robot time), and sent once a subscriber appears; the oldest go first.
BLOCKS_HELD_UNHEARD = 200

# One footstep per step period; the navigator publishes one milestone per step.
STEP_PERIOD_S = 0.5
MILESTONE_RATE_HZ = 1.0 / STEP_PERIOD_S

# Operator dead-man: heartbeats at this rate; silence longer than the timeout means stop.
HEARTBEAT_RATE_HZ = 10
HEARTBEAT_PERIOD_S = 1.0 / HEARTBEAT_RATE_HZ
HEARTBEAT_TIMEOUT_S = 0.5

# Steering stream: clients stream sticks up to this rate; a stick older than the timeout
# means stop (a lost stream is a released stick).
STEER_MAX_RATE_HZ = 50
STEER_TIMEOUT_S = 0.5
# A relay of a slower stick stream (the Foxglove bridge: Teleop sends a held button at 1 Hz)
# repeats the held stick this often, well inside the timeout; its loop runs twice as often.
STEER_REPEAT_PERIOD_S = STEER_TIMEOUT_S / 5

# Latched keys: how long a (re)starting process waits for the latches' answers.
LATCH_QUERY_TIMEOUT_S = 1.0

# The navigator's goal memory (railstep/navigator/goal): published when it changes, and
# republished unchanged this often, so a latch that (re)started or missed it holds it again.
NAVIGATOR_GOAL_REFRESH_S = 1.0
NAVIGATOR_GOAL_RATE_HZ = 1.0 / NAVIGATOR_GOAL_REFRESH_S

# Liveliness: a token appearing or vanishing is reported to subscribers within this delay.
LIVELINESS_UPDATE_S = 0.1

# MCAP recording: data on disk is never older than this (a kill -9 loses at most this much).
MCAP_FLUSH_PERIOD_S = 0.5
