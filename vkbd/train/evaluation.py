"""A fixed typing test for the policies a run considers shipping: the built-in phrases, both hands,
fixed seeds, typed exactly as `vkbd simulate` types them.

The success over the last episodes of training lags a collapse of SAC by hundreds of episodes, so a
snapshot taken on it can be a policy that already stalls; this test scores each candidate on its own.
It leaves every random generator of the training process as it found it (torch, numpy, random), so a
run with the test trains exactly as one without it.
"""

from __future__ import annotations

import random
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import torch

from vkbd.layout.schema import Layout
from vkbd.policy.io import load_policy
from vkbd.simulate.engine import phrase_jobs, run_batches
from vkbd.simulate.phrases import BUILTIN_PHRASES, read_phrases

EVAL_SEED = 0


def evaluation_phrases(layout: Layout, n: int) -> list[str]:
    """The first n built-in phrases the layout can type (lower-cased): text the runs never train on."""
    phrases, _, _ = read_phrases(BUILTIN_PHRASES, layout, lowercase=True, skip_unsupported=True)
    return phrases[:n]


@contextmanager
def untouched_generators():
    """Restore torch's, numpy's and Python's global generators afterwards (SB3 samples from them)."""
    np_state, py_state = np.random.get_state(), random.getstate()
    with torch.random.fork_rng(devices=[]):
        try:
            yield
        finally:
            np.random.set_state(np_state)
            random.setstate(py_state)


def typing_accuracy(policy_dir: Path, layout: Layout, phrases: list[str]) -> float:
    """Share of the phrases' characters whose first press after the previous one is on the intended key
    (a character that times out counts as missed), both hands, seed EVAL_SEED."""
    with untouched_generators():
        policy = load_policy(policy_dir)
        jobs, seeds = phrase_jobs(layout, phrases, 2, EVAL_SEED)
        typed = run_batches(layout, policy, jobs, seeds)
    correct = total = 0
    for hand, hand_jobs in jobs.items():
        for keys, episodes in zip(hand_jobs, typed.get(hand, [])):
            correct += sum(int(ep.key == k) for ep, k in zip(episodes, keys))
            total += len(keys)
    return correct / max(1, total)
