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
# operator follow the robot at this rate of robot time instead of every 5 ms tick; the pattern
# generator and the recorder keep the full stream.
ROBOT_VIEW_RATE_HZ = 40
ROBOT_VIEW_PERIOD_S = 1.0 / ROBOT_VIEW_RATE_HZ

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
