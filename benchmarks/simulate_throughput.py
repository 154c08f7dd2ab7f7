"""Phrases per minute of `vkbd simulate`: the batched path vs a plain one-phrase-at-a-time loop.

Bimanual, default layout, the shipped policy. The batched path steps up to 64 arms per hand together
with one policy forward per control step, in one process per core; the baseline simulates each phrase
alone (batch of one per hand, one process), as a straightforward implementation would.

    python benchmarks/simulate_throughput.py [--phrases FILE] [--limit N] [--condition mid-air]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from vkbd.layout import default_layout
from vkbd.paths import shipped_policy_dir
from vkbd.simulate.engine import SimConfig, simulate
from vkbd.simulate.phrases import BUILTIN_PHRASES, read_phrases

SHARED = Path(__file__).resolve().parents[2] / "shared" / "phrases" / "mackenzie-soukoreff-500.txt"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--phrases", type=Path, default=SHARED if SHARED.is_file() else BUILTIN_PHRASES)
    ap.add_argument("--limit", type=int, default=0, help="use only the first N phrases (0: all)")
    ap.add_argument("--baseline-limit", type=int, default=60, help="phrases for the slow baseline")
    ap.add_argument("--condition", default="mid-air")
    args = ap.parse_args()
    lay = default_layout()
    phrases, _, _ = read_phrases(args.phrases, lay, lowercase=True, skip_unsupported=True)
    if args.limit:
        phrases = phrases[:args.limit]
    policy = shipped_policy_dir(args.condition)

    t = time.perf_counter()
    simulate(lay, phrases, policy, SimConfig(condition=args.condition, seed=0))
    batched = len(phrases) / (time.perf_counter() - t) * 60

    base_phrases = phrases[:args.baseline_limit]
    t = time.perf_counter()
    for p in base_phrases:
        simulate(lay, [p], policy, SimConfig(condition=args.condition, seed=0, workers=1))
    plain = len(base_phrases) / (time.perf_counter() - t) * 60

    print(f"phrases: {args.phrases.name} ({len(phrases)} batched, {len(base_phrases)} baseline), {args.condition}, bimanual")
    print(f"batched (64 arms per hand per process, one process per core): {batched:8.0f} phrases/min")
    print(f"plain loop (one phrase at a time, one process):               {plain:8.0f} phrases/min")
    print(f"ratio: {batched / plain:.1f}x")


if __name__ == "__main__":
    main()
