"""Time of one navigator decision: self-consistent (robot-sized area) vs the Neo baseline.

Decisions are those of random walks (the property tests' kind of targets) and of Fig. 13,
timed one by one in the same run so that the ratio is fair on a noisy machine.
"""

from __future__ import annotations

import math
import random
import statistics
import time

from planar import Pose2, Stance
from services.navigator.baselines import neo_step
from services.navigator.overlap import FootOverlap
from services.navigator.paper import paper_scenario
from services.navigator.self_consistent import self_consistent_step


def decision_inputs(count: int, seed: int = 7) -> list[tuple[Stance, Pose2]]:
    """Stances met while walking to random targets, each with the target of that moment."""
    params = paper_scenario("fig13").params
    overlap = FootOverlap(params.foot)
    rng = random.Random(seed)
    inputs: list[tuple[Stance, Pose2]] = []
    while len(inputs) < count:
        stance = Stance(Pose2(0.0, 0.05, 0.0), Pose2(0.0, -0.05, 0.0))
        for _ in range(3):
            target = Pose2(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-math.pi, math.pi))
            for _ in range(40):
                milestone = self_consistent_step(params, stance, target, overlap)
                if milestone.swing is None:
                    break
                inputs.append((stance, target))
                stance = milestone.stance
    return inputs[:count]


def percentile(sorted_values: list[float], q: float) -> float:
    return sorted_values[min(len(sorted_values) - 1, int(q * len(sorted_values)))]


def main(count: int = 5000) -> None:
    params = paper_scenario("fig13").params
    overlap = FootOverlap(params.foot)
    inputs = decision_inputs(count)
    clock = time.perf_counter_ns
    proposed, neo = [], []
    for stance, target in inputs:  # interleaved: both see the same machine load
        t0 = clock()
        self_consistent_step(params, stance, target, overlap)
        t1 = clock()
        neo_step(params, stance, target, "left", overlap)
        t2 = clock()
        proposed.append((t1 - t0) / 1e3)
        neo.append((t2 - t1) / 1e3)
    proposed.sort()
    neo.sort()
    med_p, med_n = statistics.median(proposed), statistics.median(neo)
    print(f"navigator decision, {count} decisions of random walks, robot-sized area + overlap")
    print(
        f"  self-consistent: median {med_p:7.1f} us   p99 {percentile(proposed, 0.99):7.1f} us"
        f"   (goal: median <= 50 us)"
    )
    print(f"  neo baseline:    median {med_n:7.1f} us   p99 {percentile(neo, 0.99):7.1f} us")
    print(f"  ratio self-consistent / neo (medians): {med_p / med_n:.1f}")


if __name__ == "__main__":
    main()
