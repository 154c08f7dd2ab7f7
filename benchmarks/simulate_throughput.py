"""Phrases per minute of `vkbd simulate`, and its physics steps per second against raw MuJoCo.

Bimanual, default layout, the shipped policy. The batched path steps up to 64 arms per hand together
with one policy forward per control step, in one process per core; the baseline simulates each phrase
alone (batch of one per hand, one process), as a straightforward implementation would. Then, on both
cores at once, the batched simulator's mj_step calls per second (policy, motors, noise and contact
checks included) against bare `mujoco.mj_step` on the same compiled model with random controls.

    python benchmarks/simulate_throughput.py [--phrases FILE] [--limit N] [--condition mid-air] [--policy DIR]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from vkbd.layout import default_layout
from vkbd.paths import shipped_policy_dir
from vkbd.simulate.engine import SimConfig, simulate
from vkbd.simulate.phrases import BUILTIN_PHRASES, read_phrases

SHARED = Path(__file__).resolve().parents[2] / "shared" / "phrases" / "mackenzie-soukoreff-500.txt"


def batched_physics(args) -> tuple[int, float]:
    """(mj_step calls, seconds) of simulating `phrases` in this process."""
    from vkbd.env.core import TypingBatch
    from vkbd.simulate import engine

    layout, policy, condition, phrases = args
    batches = []
    original = TypingBatch.__init__

    def recording(self, *a, **kw):
        original(self, *a, **kw)
        batches.append(self)

    TypingBatch.__init__ = recording
    items = [(i, 0, p) for i, p in enumerate(phrases)]
    t = time.perf_counter()
    engine.simulate_chunk((layout, policy, SimConfig(condition=condition, workers=1), items))
    return sum(b.physics_steps for b in batches), time.perf_counter() - t


def raw_physics(args) -> tuple[int, float]:
    """(mj_step calls, seconds) of bare stepping of the same compiled model for `seconds`."""
    import mujoco

    from vkbd.model.compile import compile_model
    from vkbd.policy.io import load_policy

    layout, policy, condition, seconds = args
    model = compile_model(layout, condition, load_policy(policy).arm())
    d = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    n, t = 0, time.perf_counter()
    while time.perf_counter() - t < seconds:
        d.ctrl[:] = rng.uniform(-0.3, 0.3, model.nu)
        for _ in range(1000):
            mujoco.mj_step(model, d)
        n += 1000
        if not np.all(np.isfinite(d.qacc)):
            mujoco.mj_resetData(model, d)
    return n, time.perf_counter() - t


def physics_rates(lay, policy, condition: str, phrases: list[str], cores: int = 2) -> tuple[float, float]:
    """Physics steps per second summed over `cores` processes: (batched simulator, raw mj_step)."""
    shards = [phrases[i::cores] for i in range(cores)]
    with ProcessPoolExecutor(cores, mp_context=mp.get_context("spawn")) as pool:
        sim = list(pool.map(batched_physics, [(lay, str(policy), condition, sh) for sh in shards]))
        seconds = max(t for _, t in sim)
        raw = list(pool.map(raw_physics, [(lay, str(policy), condition, seconds)] * cores))
    return sum(n / t for n, t in sim), sum(n / t for n, t in raw)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--phrases", type=Path, default=SHARED if SHARED.is_file() else BUILTIN_PHRASES)
    ap.add_argument("--limit", type=int, default=0, help="use only the first N phrases (0: all)")
    ap.add_argument("--baseline-limit", type=int, default=60, help="phrases for the slow baseline")
    ap.add_argument("--condition", default="mid-air")
    ap.add_argument("--policy", type=Path, default=None, help="policy directory (default: the shipped one)")
    args = ap.parse_args()
    lay = default_layout()
    phrases, _, _ = read_phrases(args.phrases, lay, lowercase=True, skip_unsupported=True)
    if args.limit:
        phrases = phrases[:args.limit]
    policy = args.policy or shipped_policy_dir(args.condition)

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
    sim_rate, raw_rate = physics_rates(lay, policy, args.condition, phrases)
    print(f"physics, 2 cores: batched simulator {sim_rate:10,.0f} steps/s; raw mj_step {raw_rate:10,.0f} steps/s; "
          f"ratio {sim_rate / raw_rate:.0%}")


if __name__ == "__main__":
    main()
