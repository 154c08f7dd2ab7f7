"""How hard a policy drives its motors: the mean sum of its squared commands per control step, and what
an effort cost of weight W (`vkbd train --effort-weight W`) would charge for it beside the stage-2 time
cost, over the pointing lab's taps (vkbd.env.pointing: round targets of the lab's widths and distances,
the arm's motors and noise as the policy recorded them).

    python benchmarks/command_effort.py --policy DIR [--layout FILE] [--condition mid-air] [--weight 1e-4]
        [--arms 16] [--steps 300] [--seed 1]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from vkbd.env.typing_env import make_pointing_batch
from vkbd.layout import default_layout, load_layout
from vkbd.policy.io import load_policy
from vkbd.simulate.engine import policy_task


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policy", type=Path, required=True)
    p.add_argument("--layout", type=Path, default=None, help="the keyboard whose plane and press rule the lab takes")
    p.add_argument("--condition", default="mid-air")
    p.add_argument("--weight", type=float, default=1e-4)
    p.add_argument("--arms", type=int, default=16)
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args()
    policy = load_policy(args.policy, args.condition)
    torch.manual_seed(args.seed)
    task = policy_task(policy).model_copy(update={"count_misses": True, "episode_end": "phrase",
                                                   "effort_weight": args.weight})
    layout = load_layout(args.layout) if args.layout else default_layout()
    batch = make_pointing_batch(layout, args.condition, args.arms, task, seed=args.seed, arm=policy.arm())
    batch.curriculum.tolerance = 0.0
    for i in range(args.arms):
        batch.begin_phrase(i)
    squares = []
    for _ in range(args.steps):
        actions = policy.actor.act(torch.from_numpy(batch.observe_all())).numpy()
        squares.append(np.square(np.clip(actions, -1.0, 1.0)).sum(axis=1))
        batch.step(actions)
    mean = float(np.mean(squares))
    print(f"policy {policy.name}: {args.arms} arms x {args.steps} control steps of the lab's taps")
    print(f"sum of squared commands per step {mean:.2f} (of at most 7); effort cost at weight {args.weight:g}: "
          f"{args.weight * mean:.2e} a step, {args.weight * mean / abs(task.reward_step):.2%} of the time cost")


if __name__ == "__main__":
    main()
