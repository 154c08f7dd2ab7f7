"""Milliseconds per CrossQ update: sb3-contrib's own against vkbd's cheaper update (vkbd.train.fast_crossq).

Both learners are built on the same env (default layout, stage 1, mid-air) and replay buffer of random
transitions, with the shipped batch size, and timed one after the other in the same process on one torch
thread, for each network width given; the best of three timings of --updates updates each.

    python benchmarks/learner_update.py [--updates 200] [--hidden 128,128 256,256]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from sb3_contrib import CrossQ
from stable_baselines3.common.logger import configure

from vkbd.layout import default_layout
from vkbd.train.config import TrainConfig
from vkbd.train.sac import make_learner, stage_batch
from vkbd.train.vec_env import TypingVecEnv


def fill(model, transitions: int, seed: int = 0) -> None:
    rb, rng = model.replay_buffer, np.random.default_rng(seed)
    n, obs_dim, act_dim = rb.n_envs, rb.obs_shape[0], rb.action_dim
    for _ in range(transitions // n):
        obs = rng.standard_normal((n, obs_dim)).astype(np.float32)
        rb.add(obs, obs, rng.uniform(-1, 1, (n, act_dim)).astype(np.float32),
               rng.standard_normal(n).astype(np.float32), np.zeros(n), [{}] * n)


def ms_per_update(model, batch_size: int, updates: int) -> float:
    model.set_logger(configure(None, [""]))
    fill(model, 20_000)
    model.train(gradient_steps=20, batch_size=batch_size)
    best = float("inf")
    for _ in range(3):
        t = time.perf_counter()
        model.train(gradient_steps=updates, batch_size=batch_size)
        best = min(best, (time.perf_counter() - t) / updates * 1000)
    return best


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--updates", type=int, default=200)
    ap.add_argument("--hidden", nargs="+", default=["128,128", "256,256"])
    args = ap.parse_args()
    torch.set_num_threads(1)
    for hidden in args.hidden:
        cfg = TrainConfig(condition="mid-air", algorithm="crossq", learning_rate=1e-3,
                          hidden=tuple(int(w) for w in hidden.split(",")), out="unused")
        env = TypingVecEnv(stage_batch(cfg, default_layout(), 1, None))
        ours = ms_per_update(make_learner(cfg, env, seed=0), cfg.batch_size, args.updates)
        plain = CrossQ("MlpPolicy", env, learning_rate=cfg.learning_rate, buffer_size=cfg.buffer_size,
                       batch_size=cfg.batch_size, gamma=cfg.gamma, ent_coef=f"auto_{cfg.ent_coef_init}",
                       policy_kwargs=dict(net_arch=list(cfg.hidden)), seed=0, device="cpu")
        base = ms_per_update(plain, cfg.batch_size, args.updates)
        print(f"{hidden}: sb3-contrib CrossQ {base:6.2f} ms/update, vkbd {ours:6.2f} ms/update, "
              f"{base / ours:.2f}x")


if __name__ == "__main__":
    main()
