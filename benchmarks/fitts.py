"""Fitts' law, which the typing model never trained on: reciprocal tapping between two round targets.

    python benchmarks/fitts.py [--policy DIR] [--condition mid-air] [--layout FILE] [--arms 16] [--taps 21]

For each width W (15, 25, 35 mm) and distance D (50, 100, 150, 200 mm) on the study keyboard's plane, a
layout holds two round keys of diameter W, D apart (vkbd.env.pointing.two_targets, as the pointing lab
trains on: a press counts on a drawn target only, and one outside both is a miss, an error). The policy
(a typing policy or one of `vkbd train --lab`) taps them alternately, `--taps` times per arm; the
movement time of a tap is the time from the previous press to this one. Prints each
condition's mean movement time of correct taps, error rate and the sd of the press points along the
movement axis (ISO 9241-9's endpoint spread: every judged press, misses included, nearer the aimed
target than the one it left; a press back on the start is a slip, not aim), the error rate per W,
the fingertip's mean peak speed and the share of single-peaked speed profiles, the fit on the effective
index of difficulty (ISO 9241-9: We = 4.133 sd, IDe = log2(D / We + 1)), then the least-squares fit
over the conditions, MT = a + b * ID with ID = log2(D / W + 1), as the last line:
`R2=... a=...ms b=...ms/bit`.
"""

from __future__ import annotations

import argparse
import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from keystroke_phases import single_peaked
from vkbd.env.pointing import two_targets
from vkbd.layout import default_layout, load_layout
from vkbd.paths import shipped_policy_dir
from vkbd.policy.io import load_policy
from vkbd.simulate.engine import job_seed, run_batches
from vkbd.simulate.hands import LEFT, RIGHT

WIDTHS_MM = (15.0, 25.0, 35.0)
DISTANCES_MM = (50.0, 100.0, 150.0, 200.0)


def tap(policy, layout, arms: int, taps: int, seed: int):
    """(movement times of correct taps, errors, taps judged, peak speeds, single-peaked flags, press
    points' overshoots past the aimed target's centre along the movement axis in m, of the judged presses
    nearer the aimed target than the start)."""
    seq = np.array([i % 2 for i in range(taps)])  # a b a b ...
    seeds = {RIGHT: [job_seed(seed, 0, a, RIGHT) for a in range(arms)], LEFT: []}
    paths: dict = {}
    # no lead-in press: the first two taps of each sequence, which are not judged, are its lead-in
    episodes = run_batches(layout, policy, {RIGHT: [seq] * arms, LEFT: []}, seeds, paths=paths,
                           count_misses=True, lead_in=0)[RIGHT]
    times, errors, n, peaks, single, offsets = [], 0, 0, [], [], []
    centre_x = [float(layout.keys[k].x) for k in (0, 1)]
    half_distance = abs(centre_x[1] - centre_x[0]) / 2
    away = [math.copysign(1.0, centre_x[k] - centre_x[1 - k]) for k in (0, 1)]  # each target's far side
    dt = float(policy.metadata.get("control_dt_s", 0.02))  # the paths are sampled every control step
    for job, path in zip(episodes, paths[RIGHT]):
        p = np.array(path)
        ends = np.cumsum([math.ceil(ep.duration_s / dt - 1e-9) for ep in job])
        for k, ep in enumerate(job[2:], start=2):  # the first two taps start from the ready pose
            n += 1
            aim = int(seq[k])
            overshoot = (float(ep.xy[0]) - centre_x[aim]) * away[aim]
            if abs(overshoot) < half_distance:  # a press (not a timeout) aimed at this target
                offsets.append(overshoot)
            if ep.key == seq[k] and job[k - 1].key == seq[k - 1]:
                times.append(ep.duration_s * 1000)
                seg = p[ends[k - 1]:ends[k]]
                if len(seg) >= 2:
                    speed = np.linalg.norm(np.diff(seg, axis=0), axis=1) / dt
                    peaks.append(float(speed.max()))
                    single.append(single_peaked(speed))
            elif ep.key != seq[k]:
                errors += 1
    return times, errors, n, peaks, single, offsets


def fit(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """(b, a, R²) of the least-squares line y = a + b x."""
    b, a = np.polyfit(x, y, 1)
    return float(b), float(a), float(1 - ((y - (a + b * x)) ** 2).sum() / ((y - y.mean()) ** 2).sum())


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policy", type=Path, default=None)
    p.add_argument("--layout", type=Path, default=None, help="the keyboard whose plane and press rule the targets take")
    p.add_argument("--condition", default="mid-air")
    p.add_argument("--arms", type=int, default=16)
    p.add_argument("--taps", type=int, default=21)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    policy = load_policy(args.policy or shipped_policy_dir(args.condition), args.condition)
    base = load_layout(args.layout) if args.layout else default_layout()
    ids, mts, peaks, single, effective = [], [], [], [], []
    errors_by_w = defaultdict(lambda: [0, 0])
    print(f"policy {policy.name}, {args.condition}, {args.arms} arms x {args.taps} taps per condition")
    print(f"{'W mm':>5} {'D mm':>5} {'ID bit':>7} {'MT ms':>7} {'errors':>7} {'sd mm':>6}")
    for w in WIDTHS_MM:
        for d in DISTANCES_MM:
            times, errors, n, pk, sg, off = tap(policy, two_targets(base, w / 1000, d / 1000), args.arms, args.taps,
                                           args.seed)
            errors_by_w[w][0] += errors
            errors_by_w[w][1] += n
            peaks += pk
            single += sg
            index = math.log2(d / w + 1)
            mt = float(np.mean(times)) if times else float("nan")
            sd = float(np.std(off, ddof=1)) * 1000 if len(off) >= 2 else float("nan")
            print(f"{w:5.0f} {d:5.0f} {index:7.2f} {mt:7.0f} {errors / max(n, 1):7.1%} {sd:6.1f}")
            if times:
                ids.append(index)
                mts.append(mt)
                if np.isfinite(sd) and sd > 0:
                    effective.append((math.log2(d / (4.133 * sd) + 1), mt))
    print("errors by W: " + ", ".join(f"{w:.0f} mm {e / max(n, 1):.1%}" for w, (e, n) in errors_by_w.items()))
    print(f"peak speed {np.mean(peaks) if peaks else float('nan'):.2f} m/s, single-peaked "
          f"{np.mean(single) if single else float('nan'):.0%} of {len(single)} movements")
    if len(effective) >= 2:
        b_e, a_e, r2_e = fit(*map(np.array, zip(*effective)))
        print(f"effective (We = 4.133 sd): R2={r2_e:.3f} a={a_e:.0f}ms b={b_e:.0f}ms/bit, "
              f"throughput {np.mean([ide / (t / 1000) for ide, t in effective]):.2f} bit/s")
    if len(ids) < 2:
        print("R2=nan a=nan ms b=nan ms/bit (fewer than two conditions with a correct tap)")
        return
    b, a, r2 = fit(np.array(ids), np.array(mts))
    print(f"R2={r2:.3f} a={a:.0f}ms b={b:.0f}ms/bit")


if __name__ == "__main__":
    main()
