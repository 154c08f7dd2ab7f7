"""Fitts' law, which the model never trained on: reciprocal tapping between two round targets.

    python benchmarks/fitts.py [--policy policies/mid-air] [--condition mid-air] [--arms 16] [--taps 21]

For each width W (15, 25, 35 mm) and distance D (50, 100, 150, 200 mm) on the study keyboard's plane, a
layout holds two round keys of diameter W, D apart (and a space bar far away, which every layout needs).
The policy taps them alternately, `--taps` times per arm; the movement time of a tap is the time from
the previous hit to this one. Prints each condition's mean movement time of correct taps and error rate,
then the least-squares fit over the conditions, MT = a + b * ID with ID = log2(D / W + 1), as
`R2=... a=...ms b=...ms/bit`.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from vkbd.layout import default_layout
from vkbd.layout.schema import Layout
from vkbd.paths import shipped_policy_dir
from vkbd.policy.io import load_policy
from vkbd.simulate.engine import job_seed, run_batches
from vkbd.simulate.hands import LEFT, RIGHT

WIDTHS_MM = (15.0, 25.0, 35.0)
DISTANCES_MM = (50.0, 100.0, 150.0, 200.0)


def two_targets(base: Layout, width_m: float, distance_m: float) -> Layout:
    keys = [dict(label="a", x=-distance_m / 2, y=0.0, shape="circle", size_m=width_m),
            dict(label="b", x=distance_m / 2, y=0.0, shape="circle", size_m=width_m),
            dict(label="space", x=0.0, y=-0.15, shape="rectangle", size_m=(0.06, 0.018))]
    return Layout(name=f"fitts-w{width_m * 1000:.0f}-d{distance_m * 1000:.0f}", pose=base.pose, keys=keys)


def tap(policy, layout: Layout, arms: int, taps: int, seed: int) -> tuple[list[float], int, int]:
    seq = np.array([i % 2 for i in range(taps)])  # a b a b ...
    seeds = {RIGHT: [job_seed(seed, 0, a, RIGHT) for a in range(arms)], LEFT: []}
    episodes = run_batches(layout, policy, {RIGHT: [seq] * arms, LEFT: []}, seeds)[RIGHT]
    times, errors, n = [], 0, 0
    for job in episodes:
        for k, ep in enumerate(job[2:], start=2):  # the first two taps start from the ready pose
            n += 1
            if ep.key == seq[k] and job[k - 1].key == seq[k - 1]:
                times.append(ep.duration_s * 1000)
            elif ep.key != seq[k]:
                errors += 1
    return times, errors, n


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policy", type=Path, default=None)
    p.add_argument("--condition", default="mid-air")
    p.add_argument("--arms", type=int, default=16)
    p.add_argument("--taps", type=int, default=21)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    policy = load_policy(args.policy or shipped_policy_dir(args.condition), args.condition)
    base = default_layout()
    ids, mts = [], []
    print(f"policy {policy.name}, {args.condition}, {args.arms} arms x {args.taps} taps per condition")
    print(f"{'W mm':>5} {'D mm':>5} {'ID bit':>7} {'MT ms':>7} {'errors':>7}")
    for w in WIDTHS_MM:
        for d in DISTANCES_MM:
            times, errors, n = tap(policy, two_targets(base, w / 1000, d / 1000), args.arms, args.taps, args.seed)
            index = math.log2(d / w + 1)
            mt = float(np.mean(times)) if times else float("nan")
            print(f"{w:5.0f} {d:5.0f} {index:7.2f} {mt:7.0f} {errors / max(n, 1):7.1%}")
            if times:
                ids.append(index)
                mts.append(mt)
    x, y = np.array(ids), np.array(mts)
    b, a = np.polyfit(x, y, 1)
    r2 = 1 - ((y - (a + b * x)) ** 2).sum() / ((y - y.mean()) ** 2).sum()
    print(f"R2={r2:.3f} a={a:.0f}ms b={b:.0f}ms/bit")


if __name__ == "__main__":
    main()
