"""How long after each watchdog hold a walk went on, in robot time and in wall time, from a
recording (``python -m bench.resume_times RUN.mcap``; not part of ``make bench``).

For the recording of a kill test: a hold starts 0.1 s of robot time after the last joint
command (the pattern generator or the router killed). For each hold it prints when the robot's
watchdog released it, and when the base was first 2 cm closer to the last target than at the
release (what ``tests/test_failsafe_kills.py`` calls walking on), each in robot time (the
states' ``t``) and in wall time (their receive times).
"""

from __future__ import annotations

import json
import math
import sys

from mcap.reader import make_reader

PROGRESS_M = 0.02


def holds(path: str) -> list[dict[str, float]]:
    goal: tuple[float, float] | None = None
    found, current, holding = [], None, False
    with open(path, "rb") as stream:
        topics = ["railstep/robot/state", "railstep/target"]
        for _schema, channel, message in make_reader(stream).iter_messages(topics=topics):
            data, wall = json.loads(message.data), message.log_time / 1e9
            if channel.topic == "railstep/target":
                goal = (data["x"], data["y"])
                continue
            distance = math.inf if goal is None else math.dist(goal, data["base"][:2])
            if data["holding"] and not holding:
                current = {"t": data["t"], "wall": wall}
            elif holding and not data["holding"] and current is not None:
                current.update(released=data["t"], released_wall=wall, distance=distance)
            if current and "distance" in current and distance <= current["distance"] - PROGRESS_M:
                current.update(walking=data["t"], walking_wall=wall)
                found.append(current)
                current = None
            holding = data["holding"]
    return found


def main() -> None:
    for hold in holds(sys.argv[1]):
        print(
            f"hold at {hold['t']:8.2f} s: released +{hold['released'] - hold['t']:.2f} s, "
            f"walking on +{hold['walking'] - hold['t']:.2f} s of robot time; "
            f"+{hold['walking_wall'] - hold['wall']:.2f} s of wall time"
        )


if __name__ == "__main__":
    main()
