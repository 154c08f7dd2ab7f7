"""What runs on a dask worker: one keyboard typing one shard of the compared phrases in one condition.

A task carries plain data (layout dict, phrases, policy bytes), as a sweep's does. Phrases keep their
ids in the phrases file, and each (phrase, repeat, hand) draws its noise from a generator seeded by
(seed, phrase id, repeat, hand) alone, and each character of it from (that, its position), so every
keyboard types each keystroke of a phrase with the same random streams (common random numbers), whatever
the shard, batch or worker, and whatever the keystrokes before it took.
"""

from __future__ import annotations

import os
import socket
import time
from dataclasses import dataclass

from vkbd.sweep.worker import PolicyBlob, materialize_policy

TOUCH_COLUMNS = ("phrase_id", "repeat", "touch_index", "t_ms", "x_m", "y_m", "key", "intended", "hand")
PHRASE_COLUMNS = ("phrase_id", "repeat", "stimulus", "typed", "n_touches", "duration_ms", "wpm", "cer", "iki_ms")


@dataclass(frozen=True)
class CompareTask:
    task_id: str
    condition: str
    keyboard: int  # index into the plan's keyboards
    layout: dict  # Layout.model_dump()
    items: tuple[tuple[int, int, str], ...]  # (phrase id, repeat, phrase)
    hands: int
    seed: int
    policy: PolicyBlob


def run_compare_task(task: CompareTask) -> dict:
    """Simulate the task's phrases; per-phrase rows and per-touch rows (plain lists of dicts)."""
    from vkbd.layout.schema import Layout
    from vkbd.simulate.engine import SimConfig, simulate_chunk

    t0 = time.monotonic()
    layout = Layout.model_validate(task.layout)
    cfg = SimConfig(condition=task.condition, hands=task.hands, seed=task.seed, workers=1)
    # every job has its own (seed, phrase, repeat, hand) generator
    touches, phrases = simulate_chunk((layout, str(materialize_policy(task.policy)), cfg, list(task.items)))
    return dict(task=task.task_id, condition=task.condition, keyboard=task.keyboard,
                phrases=[{k: r[k] for k in PHRASE_COLUMNS} for r in phrases],
                touches=[{k: t[k] for k in TOUCH_COLUMNS} for t in touches],
                worker=f"{socket.gethostname()}:{os.getpid()}", elapsed_s=round(time.monotonic() - t0, 3))
