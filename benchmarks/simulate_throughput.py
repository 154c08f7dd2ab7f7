"""Phrases per minute of `vkbd simulate`, and its physics steps per second against raw MuJoCo.

Bimanual, default layout, the shipped policy. The batched path steps up to 64 arms per hand together
with one policy forward per control step, in one process per core; the baseline simulates each phrase
alone (batch of one per hand, one process), as a straightforward implementation would. Then, on both
cores at once, the batched simulator's mj_step calls per second (policy, motors, noise and contact
checks included) against two baselines of bare MuJoCo on the same compiled model:

- random controls: `mujoco.mj_step` in a loop, each control held for 1,000 steps (the arm comes to rest
  against its joint limits, so its steps are not a typing arm's: they cost less);
- replayed: the simulator's own physics, every arm's trajectory (its start state, warm-start included,
  and the control of every physics step) replayed in MuJoCo's C loop (`mujoco.rollout`), so the same
  steps with the same constraints and contacts, without any Python between them. The replay checks
  that it ends each trajectory in the simulator's state, bit for bit.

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


class _Recorder:
    """Stands in for the `mujoco` module in `vkbd.env.core`: every arm's trajectories, each from its start
    state (after the reset's calls that set it) through the controls of its physics steps."""

    def __init__(self):
        import mujoco

        self.mujoco = mujoco
        self.spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.segments: list[dict] = []
        self._open: dict[int, dict] = {}  # id(MjData) -> the trajectory it is on

    def __getattr__(self, name):
        attr = getattr(self.mujoco, name)
        if name.startswith("mj_") and name != "mj_step":  # resets, forward, inverse: a new start state
            def call(model, d, *a, _f=attr, **kw):
                seg = self._open.pop(id(d), None)
                if seg is not None:
                    seg["final"] = self._state(model, d)
                return _f(model, d, *a, **kw)
            return call
        return attr

    def _state(self, model, d) -> np.ndarray:
        s = np.empty(self.mujoco.mj_stateSize(model, self.spec))
        self.mujoco.mj_getState(model, d, s, self.spec)
        return s

    def mj_step(self, model, d) -> None:
        seg = self._open.get(id(d))
        if seg is None:
            seg = {"model": model, "state0": self._state(model, d), "warmstart0": d.qacc_warmstart.copy(),
                   "ctrl": []}
            self._open[id(d)] = seg
            self.segments.append(seg)
        seg["ctrl"].append(d.ctrl.copy())
        self.mujoco.mj_step(model, d)
        seg["end"] = d  # its last state: read at the next reset of d, or at the end of the run

    def close(self) -> None:
        """Record each trajectory's last state (the open ones are still in their MjData)."""
        for seg in self._open.values():
            seg["final"] = self._state(seg["model"], seg["end"])


def replayed_physics(args) -> tuple[int, float, int]:
    """(physics steps, seconds, trajectories that did not end in the simulator's state) of replaying
    every arm trajectory of simulating `phrases` in MuJoCo's C rollout, one trajectory per call."""
    import mujoco
    from mujoco import _rollout

    from vkbd.env import core
    from vkbd.simulate import engine

    layout, policy, condition, phrases = args
    rec = _Recorder()
    core.mujoco = rec
    try:
        engine.simulate_chunk((layout, policy, SimConfig(condition=condition, workers=1),
                               [(i, 0, p) for i, p in enumerate(phrases)]))
    finally:
        core.mujoco = mujoco
    rec.close()
    segments = [s for s in rec.segments if s["ctrl"]]
    inputs = [([s["model"]], s["state0"][None], np.array(s["ctrl"])[None], s["warmstart0"][None]) for s in segments]
    data = [mujoco.MjData(segments[0]["model"])]
    outputs = [np.empty((1, len(s["ctrl"]), len(s["state0"]))) for s in segments]
    runner = _rollout.Rollout(nthread=0)  # on this thread, no checks: MuJoCo's C loop and nothing else
    ctrl_spec = int(mujoco.mjtState.mjSTATE_CTRL)
    t = time.perf_counter()
    for (model, state0, ctrl, ws), out in zip(inputs, outputs):
        runner.rollout(model, data, ctrl.shape[1], ctrl_spec, state0, ws, ctrl, out, None)
    seconds = time.perf_counter() - t
    differ = sum(1 for s, out in zip(segments, outputs) if not np.array_equal(out[0, -1], s["final"]))
    return sum(len(s["ctrl"]) for s in segments), seconds, differ


def physics_rates(lay, policy, condition: str, phrases: list[str], cores: int = 2) -> tuple[float, float, float, int]:
    """Physics steps per second summed over `cores` processes: (batched simulator, raw mj_step with
    random controls, the simulator's trajectories replayed; replayed trajectories that differed)."""
    shards = [phrases[i::cores] for i in range(cores)]
    with ProcessPoolExecutor(cores, mp_context=mp.get_context("spawn")) as pool:
        sim = list(pool.map(batched_physics, [(lay, str(policy), condition, sh) for sh in shards]))
        seconds = max(t for _, t in sim)
        raw = list(pool.map(raw_physics, [(lay, str(policy), condition, seconds)] * cores))
        replay = list(pool.map(replayed_physics, [(lay, str(policy), condition, sh) for sh in shards]))
    return (sum(n / t for n, t in sim), sum(n / t for n, t in raw), sum(n / t for n, t, _ in replay),
            sum(d for _, _, d in replay))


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
    sim_rate, raw_rate, replay_rate, differ = physics_rates(lay, policy, args.condition, phrases)
    print(f"physics, 2 cores: batched simulator {sim_rate:10,.0f} steps/s")
    print(f"  raw mj_step, random controls:          {raw_rate:10,.0f} steps/s; ratio {sim_rate / raw_rate:.0%}")
    print(f"  its own trajectories replayed in C:    {replay_rate:10,.0f} steps/s; ratio {sim_rate / replay_rate:.0%}"
          f" ({differ} trajectories ended elsewhere)")


if __name__ == "__main__":
    main()
