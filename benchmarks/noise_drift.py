"""How far the motor noise alone moves a still fingertip: the sensory delay's view of the noise.

    python benchmarks/noise_drift.py [--policy DIR] [--condition mid-air] [--arms 128]

Each arm starts at the ready pose with the motors holding it against gravity (`start_motor` hold) and
keeps commanding that holding activation; only the motor noise of the policy's recorded model (its sds
and sample interval) moves it. Prints, for the whole noise, its constant part alone and its
signal-dependent part alone, the fingertip's displacement from its start (the root of the summed
per-axis variances over the arms) after 60, 100, 160 and 200 ms: 60 and 100 ms are how late the delayed
policies feel their joints and see their fingertip (docs/arm-model.md), so the figure is what a
delayed policy cannot have corrected when it presses.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from vkbd.env.core import TypingBatch
from vkbd.env.stimuli import JobQueue
from vkbd.layout import default_layout, load_layout
from vkbd.paths import shipped_policy_dir
from vkbd.policy.io import load_policy
from vkbd.simulate.engine import _fixed_curriculum, policy_task

HORIZONS_MS = (60, 100, 160, 200)


def drift(policy, layout, task, arms: int, seed: int) -> tuple[float, list[float]]:
    """(mean |holding command|, the fingertip's displacement in mm after each of HORIZONS_MS)."""
    jobs = [np.array([0, 1])] * arms
    b = TypingBatch(layout, policy.condition, arms, task, JobQueue(jobs, [(seed, i) for i in range(arms)]),
                    _fixed_curriculum(0.0), arm=policy.arm())
    for i in range(arms):
        b.begin_phrase(i)
    hold = b.excitation.copy()
    start = np.array([b.fingertip(i).copy() for i in range(arms)])
    steps = {round(ms / 1000 / task.control_dt_s): ms for ms in HORIZONS_MS}
    out = []
    for k in range(1, max(steps) + 1):
        b.step(hold)
        if k in steps:
            tip = np.array([b.fingertip(i).copy() for i in range(arms)])
            out.append(float(np.sqrt((tip - start).var(axis=0).sum())) * 1000)
    return float(np.abs(hold).mean()), out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policy", type=Path, default=None)
    p.add_argument("--condition", default="mid-air")
    p.add_argument("--layout", type=Path, default=None)
    p.add_argument("--arms", type=int, default=128)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    policy = load_policy(args.policy or shipped_policy_dir(args.condition), args.condition)
    layout = load_layout(args.layout) if args.layout else default_layout()
    base = policy_task(policy).model_copy(update={"start_motor": "hold", "episode_s": 10.0})
    noise = base.noise
    print(f"policy {policy.name}: noise sd {noise.signal_sd} x |u| + {noise.constant_sd}, each draw held "
          f"{noise.interval_s * 1000:.0f} ms; {args.arms} arms holding the ready pose")
    print(f"{'noise':<18}" + "".join(f"{ms:>8} ms" for ms in HORIZONS_MS))
    for name, update in (("whole", {}), ("constant only", {"signal_sd": 0.0}),
                         ("signal-dep. only", {"constant_sd": 0.0})):
        task = base.model_copy(update={"noise": noise.model_copy(update=update)})
        u, mm = drift(policy, layout, task, args.arms, args.seed)
        print(f"{name:<18}" + "".join(f"{v:8.1f} mm" for v in mm) + f"   (mean |holding command| {u:.3f})")


if __name__ == "__main__":
    main()
