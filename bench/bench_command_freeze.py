"""A dead controller's freeze at each command lag: the service cores in one process (robot core on
PyBullet DIRECT, pattern generator node, navigator node) walk to a world target and the
commands stop for FREEZE_TICKS ticks at one of FREEZE_AT (robot s), then come back; printed:
at which instants the robot fell, in lockstep, at one tick of lag with the pattern generator's
lookahead (what `railstep up --command-lag 1` runs) and at one tick without it (before issue
16's lookahead); lockstep also without the joint commander's roll feedback. Exactly
repeatable: no clock, no process.

Run: ``.venv/bin/python -m bench.bench_command_freeze``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.test_control_link_lag import FREEZE_TICKS  # noqa: E402

FREEZE_AT = (2.45, 2.9, 3.3, 3.7, 4.1, 4.5)  # robot s of the walk: mid-swing and mid-support
WALK_S = 12.0
VARIANTS = {  # name: (command lag in ticks, the pattern generator's lookahead in ticks,
    # the joint commander's roll feedback gain: None for the default)
    "lockstep": (0, 0, None),
    "lockstep, no roll feedback": (0, 0, 0.0),
    "lag 1, lookahead 1": (1, 1, None),
    "lag 1, no lookahead": (1, 0, None),
}


def fell(lag: int, lookahead: int, freeze_at: float, tilt_gain: float | None) -> bool:
    """Whether the walk with a freeze at ``freeze_at`` (robot s) fell."""
    from tests.test_control_link_lag import walk_with_a_freeze

    return walk_with_a_freeze(lag, lookahead, freeze_at, WALK_S, tilt_gain)[1].fallen


def main() -> None:
    started = time.monotonic()
    for name, (lag, lookahead, gain) in VARIANTS.items():
        falls = [at for at in FREEZE_AT if fell(lag, lookahead, at, gain)]
        where = ", ".join(f"{at:g} s" for at in falls) or "none"
        print(f"{name:20s}: {len(falls)} falls in {len(FREEZE_AT)} freezes of "
              f"{FREEZE_TICKS} ticks (at {where})", flush=True)  # fmt: skip
    print(f"({time.monotonic() - started:.0f} s)")


if __name__ == "__main__":
    main()
