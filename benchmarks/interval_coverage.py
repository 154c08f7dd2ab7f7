"""How often the 95 % interval of `vkbd.intervals` covers the true mean, by number of phrases.

Per-phrase IKIs shaped like simulated ones (lognormal around 300 ms, 20 % stalled phrases near the 3 s
limit's 2.4 s), against the normal approximation the commands printed before; the evidence for the
"unreliable under 10 phrases" caveat (docs/decisions.md, Intervals).

    python benchmarks/interval_coverage.py [--samples 1000]
"""

from __future__ import annotations

import argparse

import numpy as np

from vkbd.intervals import mean_interval


def phrase_ikis(rng: np.random.Generator, n: int) -> np.ndarray:
    iki = rng.lognormal(np.log(300), 0.4, n)
    stalled = rng.random(n) < 0.2
    iki[stalled] = 2400 + rng.random(int(stalled.sum())) * 100
    return iki


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1000)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    true_mean = phrase_ikis(rng, 2_000_000).mean()
    print("| phrases | bootstrap coverage | normal coverage | normal lower end below 0 |")
    print("|---|---|---|---|")
    for n in (2, 5, 10, 20, 50):
        boot = normal = negative = 0
        for r in range(args.samples):
            v = phrase_ikis(rng, n)
            iv = mean_interval(v, n_resamples=1000, seed=r)
            half = 1.96 * v.std(ddof=1) / np.sqrt(n)
            boot += iv.low <= true_mean <= iv.high
            normal += v.mean() - half <= true_mean <= v.mean() + half
            negative += v.mean() - half < 0
        s = args.samples
        print(f"| {n} | {boot / s:.0%} | {normal / s:.0%} | {negative / s:.0%} of samples |")


if __name__ == "__main__":
    main()
