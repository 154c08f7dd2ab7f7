"""Bimanual typing simulation at scale (Sect. 3.6).

Each hand of each (phrase, repeat) is one *job*: the right-arm agent typing that hand's characters, on
the keyboard (right hand) or on its mirror image (left hand, touches reflected back). A hand's arm keeps
its state through the phrase and is frozen while the other hand moves, so the two hands of a phrase can
be simulated independently and their movement times interleaved afterwards. Many jobs step together in
one batch per hand, with one batched policy forward per control step; chunks of phrases run in
parallel processes. Each job draws all its randomness (reset pose, policy sampling, motor noise) from
its own generator, seeded by (seed, phrase, repeat, hand) (`job_seed`) and from the second character on by
(that, the character's position), and the policy always runs on a
batch of the same shape, so a phrase's trace depends neither on its neighbours nor on the batch size or
worker count. The condition is the policy's own: `simulate` checks it against the requested one once.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np
import pandas as pd
import torch

from vkbd import metrics
from vkbd.env.core import TaskConfig, TypingBatch
from vkbd.env.curriculum import Curriculum, CurriculumConfig
from vkbd.env.noise import MotorNoise
from vkbd.env.stimuli import JobQueue
from vkbd.layout.schema import SPACE, Layout, mirror_keyboard_xy, mirror_layout
from vkbd.policy.io import LoadedPolicy, load_policy
from vkbd.simulate import pool
from vkbd.simulate.hands import LEFT, RIGHT, plan_jobs

BETA = 141.28 / 170.0  # hand-alternating / same-hand IKI ratio for non-touch-typists (Feit et al. 2016)
MIN_CHUNK = 32  # (phrase, repeat) pairs per task at least; a task is one batch, whose slots refill
MAX_SLOTS = 64  # arms per hand and batch
POLICY_ROWS = 2 * MAX_SLOTS  # the policy always sees this many rows (padded): same shape, same arithmetic
# Presses a hand makes before its share of a phrase, not recorded, on the key under its start (the keyboard's
# centre): in a transcription session a phrase follows a press, so its first character starts from a hand
# in its typing posture, not from the reset pose (docs/decisions.md, "A phrase follows a press")
LEAD_IN = 1


@dataclass(frozen=True)
class SimConfig:
    condition: str  # what the policy must have been trained for
    hands: int = 2
    repeats: int = 1
    seed: int = 0
    dataset: str = "vkbd-sim"
    workers: int = 0  # 0: one per core
    beta: float = BETA


@dataclass
class Episode:
    key: int  # -1: no hit within the time limit
    xy: tuple[float, float]
    duration_s: float


def _fixed_curriculum(tolerance: float) -> Curriculum:
    return Curriculum(CurriculumConfig(initial_m=max(tolerance, 1e-9), floor_m=max(tolerance, 1e-9)), tolerance=tolerance)


def policy_task(policy: LoadedPolicy) -> TaskConfig:
    """The stage-2 task a policy was trained for: its noise, control period, observation layout, rewards."""
    meta = policy.metadata
    return TaskConfig(stage=2, noise=MotorNoise.recorded(meta.get("noise", {}), policy.arm().motor.actuator, meta.get("control_dt_s", 0.02)),
                      control_dt_s=meta.get("control_dt_s", 0.02),
                      obs_layout=policy.obs_layout, **meta.get("task", {}))


def job_seed(seed: int, phrase_id: int, repeat: int, hand: str) -> tuple[int, int, int, int]:
    """The seed of one job's generator: a hand's typing of a phrase depends on nothing else."""
    return (seed, phrase_id, repeat, 0 if hand == RIGHT else 1)


def phrase_jobs(layout: Layout, phrases: list[str], hands: int, seed: int) -> tuple[dict, dict]:
    """(jobs, seeds) for `run_batches`: every phrase as one job per hand, each with its job seed (repeat 0)."""
    jobs: dict[str, list[np.ndarray]] = {RIGHT: [], LEFT: []}
    seeds: dict[str, list] = {RIGHT: [], LEFT: []}
    for phrase_id, phrase in enumerate(phrases):
        for hand, job in plan_jobs(layout, phrase, hands).jobs.items():
            jobs[hand].append(job.keys)
            seeds[hand].append(job_seed(seed, phrase_id, 0, hand))
    return jobs, seeds


def lead_in_keys(layout: Layout, lead_in: int = LEAD_IN) -> np.ndarray:
    """The key indices a hand presses before its share of a phrase: the key nearest the keyboard's centre."""
    return np.full(max(0, int(lead_in)), int(layout.nearest_key(np.zeros(2))[0]), dtype=int)


def run_batches(layout: Layout, policy: LoadedPolicy, jobs: dict[str, list[np.ndarray]], seeds: dict[str, list],
                paths: dict[str, list[list]] | None = None, count_misses: bool = False,
                on_chars=None, lead_in: int = LEAD_IN) -> dict[str, list[list[Episode]]]:
    """Type every job of both hands, in the policy's condition; returns, per hand and job, one Episode per
    character.

    Each job begins with `lead_in` presses of the key nearest the keyboard's centre, under the reset pose,
    typed from there and left out of everything returned: episodes, paths and progress.

    `seeds[hand][j]` seeds job j's generator (`job_seed`). With `paths`, also appends each job's fingertip
    position (keyboard frame, x y z) every control step. `count_misses`: a press outside every key ends
    the character as an error (key -1), as a pointing experiment scores it. `on_chars(n)`: n more
    characters typed (progress).
    """
    meta = policy.metadata
    task = policy_task(policy).model_copy(update={"count_misses": count_misses})
    tolerance = float(meta.get("stages", {}).get("2", {}).get("tolerance_m", 0.0))
    layouts = {RIGHT: layout, LEFT: mirror_layout(layout)}
    batches: dict[str, TypingBatch] = {}
    results: dict[str, list[list[Episode]]] = {}
    arm = policy.arm()
    lead = max(0, int(lead_in))  # lead_in_keys(layout, lead) has this many keys
    for hand, seqs in jobs.items():
        results[hand] = [[None] * len(s) for s in seqs]  # type: ignore[list-item]
        if not seqs:
            continue
        lead_keys = lead_in_keys(layouts[hand], lead)
        typed = [np.concatenate([lead_keys, np.asarray(s, dtype=int)]) for s in seqs]
        # every job reseeds the slot that types it, so the batch's own seed never draws anything
        b = TypingBatch(layouts[hand], policy.condition, min(MAX_SLOTS, len(seqs)), task,
                        JobQueue(typed, seeds[hand]), _fixed_curriculum(tolerance), seed=0, arm=arm)
        b.terminal_observations = False  # nothing learns from them here
        for i in range(b.n):
            b.begin_phrase(i)
        batches[hand] = b
        if paths is not None:
            paths[hand] = [[] for _ in seqs]
    n_act = meta.get("act_dim", 7)
    while True:
        active = {hand: np.array([not s.finished for s in b.state]) for hand, b in batches.items()}
        if not any(a.any() for a in active.values()):
            break
        obs = [b.observe_all() for b in batches.values()]
        rows = sum(len(o) for o in obs)
        o_all = np.concatenate(obs + [np.zeros((POLICY_ROWS - rows, obs[0].shape[1]), np.float32)])
        # each active arm's policy noise from its own job's generator
        n_all = np.zeros((POLICY_ROWS, n_act), np.float32)
        row = 0
        for hand, b in batches.items():
            for i in np.flatnonzero(active[hand]):
                n_all[row + i] = b.rngs[i].standard_normal(n_act)
            row += b.n
        actions = policy.actor.act(torch.from_numpy(o_all), noise=torch.from_numpy(n_all)).numpy()[:rows]
        start = 0
        for (hand, b), o in zip(batches.items(), obs):
            a = actions[start:start + len(o)]
            start += len(o)
            if paths is not None:
                serials = [s.serial for s in b.state]
                leading = [s.pos < lead for s in b.state]
            _, term, trunc, infos, _ = b.step(a, active=active[hand])
            if paths is not None:
                for i in np.flatnonzero(active[hand]):
                    if b.state[i].serial != serials[i] or b.state[i].finished or leading[i]:
                        continue  # the job ended this step and the arm was reset for the next one, or a lead-in
                    paths[hand][serials[i]].append(b.layout.to_keyboard(b.fingertip(i)).copy())
            for i in np.flatnonzero(term | trunc):
                info = infos[i]
                if "phrase_serial" not in info or info["char_pos"] < lead:
                    continue  # physics restart (never expected with a trained policy), or a lead-in press
                hit = info.get("hit")
                ep = Episode(hit.key if hit else -1, tuple(hit.xy) if hit else (math.nan, math.nan),
                             info["episode_s"])
                results[hand][info["phrase_serial"]][info["char_pos"] - lead] = ep
                if on_chars:
                    on_chars(1)
    return results


def simulate_chunk(args, on_chars=pool.report) -> tuple[list[dict], list[dict]]:
    """Simulate one chunk of (phrase_id, repeat, phrase) items; returns touch rows and phrase rows.
    `on_chars(n)`: progress, in characters typed (by default to the pool's parent)."""
    layout, policy_dir, cfg, items = args
    torch.set_num_threads(1)
    policy = load_policy(policy_dir)  # `simulate` checked its condition
    condition, participant = policy.condition, f"{policy.name}/seed{cfg.seed}"
    plans = []  # per item: its plan and the job index of each hand
    jobs: dict[str, list[np.ndarray]] = {RIGHT: [], LEFT: []}
    seeds: dict[str, list] = {RIGHT: [], LEFT: []}
    for phrase_id, repeat, phrase in items:
        plan = plan_jobs(layout, phrase, cfg.hands)
        job_of = {}
        for hand, job in plan.jobs.items():
            job_of[hand] = len(jobs[hand])
            jobs[hand].append(job.keys)
            seeds[hand].append(job_seed(cfg.seed, phrase_id, repeat, hand))
        plans.append((phrase_id, repeat, phrase, plan, job_of))
    episodes = run_batches(layout, policy, jobs, seeds, on_chars=on_chars)
    touch_rows, phrase_rows = [], []
    for phrase_id, repeat, phrase, plan, job_of in plans:
        per_char: list[Episode] = [None] * len(plan.labels)  # type: ignore[list-item]
        for hand, job in job_of.items():
            for k, j in enumerate(plan.jobs[hand].positions):
                per_char[j] = episodes[hand][job][k]
        touches = [dict(dataset=cfg.dataset, participant=participant, condition=condition, phrase_id=phrase_id,
                        repeat=repeat, stimulus=phrase, touch_index=n, **t)
                   for n, t in enumerate(compose_touches(layout, plan.labels, plan.hands, per_char, cfg.beta))]
        touch_rows += touches
        phrase_rows.append(phrase_row(cfg.dataset, participant, condition, phrase_id, repeat, phrase, touches))
    return touch_rows, phrase_rows


def compose_touches(layout: Layout, labels: list[str], hands: list[str], per_char: list[Episode],
                    beta: float = BETA) -> list[dict]:
    """Interleave the hands' episodes into one timeline (Fig. 4 of the paper).

    Time counts from the first touch; each later touch comes after the movement times of the characters
    since the previous touch (an unregistered character's time still passes), scaled by beta when the
    hand changes. Left-hand touches are reflected back onto the real keyboard.
    """
    t_ms, elapsed, prev_hand, touches = 0.0, 0.0, None, []
    for j, ep in enumerate(per_char):
        elapsed += ep.duration_s
        if ep.key < 0:
            continue
        if prev_hand is not None:
            t_ms += 1000.0 * elapsed * (beta if hands[j] != prev_hand else 1.0)
        elapsed, prev_hand = 0.0, hands[j]
        xy = np.array(ep.xy)
        if hands[j] == LEFT:
            xy = mirror_keyboard_xy(xy)
        touches.append(dict(t_ms=round(t_ms, 3), x_m=float(xy[0]), y_m=float(xy[1]),
                            key=layout.keys[int(layout.key_at(xy))].label, intended=labels[j], hand=hands[j]))
    return touches


def phrase_row(dataset, participant, condition, phrase_id, repeat, stimulus, touches: list[dict]) -> dict:
    typed = "".join(" " if t["key"] == SPACE else t["key"] for t in touches)
    times = [t["t_ms"] for t in touches]
    duration_ms = times[-1] - times[0] if len(times) > 1 else 0.0
    return dict(dataset=dataset, participant=participant, condition=condition, phrase_id=phrase_id, repeat=repeat,
                stimulus=stimulus, typed=typed, n_touches=len(touches), duration_ms=round(duration_ms, 3),
                wpm=metrics.wpm(typed, duration_ms / 1000.0), cer=metrics.cer(stimulus, typed),
                iki_ms=metrics.mean_iki_ms(times))


def chunk_size(n_items: int, workers: int) -> int:
    """Items per task: one task per worker, so that each batch's slots refill from its queue and only the
    last jobs of a worker type with a part of its arms (traces do not depend on it: every job reseeds its
    slot, and the policy sees a fixed number of rows)."""
    return max(MIN_CHUNK, math.ceil(n_items / max(1, workers)))


def simulate(layout: Layout, phrases: list[str], policy: LoadedPolicy | str | os.PathLike, cfg: SimConfig,
             progress=None):
    """Simulate every phrase `cfg.repeats` times; returns (touches, phrases) DataFrames. A policy directory
    is loaded and checked against `cfg.condition` here (a loaded policy was checked by whoever loaded it).
    `progress(n)`: n more characters typed (`n_characters` is the total), also while a chunk runs."""
    if not isinstance(policy, LoadedPolicy):
        policy = load_policy(policy, cfg.condition)
    items = [(pid, r, p) for r in range(cfg.repeats) for pid, p in enumerate(phrases)]
    workers = cfg.workers or min(math.ceil(len(items) / MIN_CHUNK), os.cpu_count() or 1)
    chunk = chunk_size(len(items), workers)
    tasks = [(layout, str(policy.directory), cfg, items[i:i + chunk]) for i in range(0, len(items), chunk)]
    if workers <= 1:
        outputs = [simulate_chunk(t, on_chars=progress) for t in tasks]
    else:
        outputs = pool.run_in_pool(simulate_chunk, tasks, workers, progress)
    touches = [row for o in outputs for row in o[0]]
    rows = [row for o in outputs for row in o[1]]
    tdf = pd.DataFrame(touches, columns=["dataset", "participant", "condition", "phrase_id", "repeat", "stimulus",
                                         "touch_index", "t_ms", "x_m", "y_m", "key", "intended", "hand"])
    if tdf.empty:  # a trace without touches keeps its numeric columns numeric
        tdf = tdf.astype({"phrase_id": "int64", "repeat": "int64", "touch_index": "int64", "t_ms": "float64",
                          "x_m": "float64", "y_m": "float64"})
    pdf = pd.DataFrame(rows).sort_values(["repeat", "phrase_id"], kind="stable").reset_index(drop=True)
    tdf = tdf.sort_values(["repeat", "phrase_id", "touch_index"], kind="stable").reset_index(drop=True)
    return tdf, pdf


def check_kde_word(layout: Layout, word: str) -> None:
    """The trajectory-density figure's word must be typable on the layout (checked before any work)."""
    from vkbd.errors import VkbdError

    bad = sorted({c for c in word if c not in layout.chars})
    if bad or not word:
        raise VkbdError(f"--kde-word {word!r}: the layout cannot type {', '.join(map(repr, bad)) or 'an empty word'}")


def n_characters(phrases: list[str], repeats: int) -> int:
    """What `simulate`'s progress counts up to."""
    return sum(map(len, phrases)) * repeats


def word_trajectories(layout: Layout, policy: LoadedPolicy, word: str, repeats: int, seed: int = 0,
                      hands: int = 2) -> np.ndarray:
    """Fingertip positions (keyboard frame, x y; left hand reflected back) while typing `word` `repeats` times."""
    check_kde_word(layout, word)
    plan = plan_jobs(layout, word, hands)
    jobs: dict[str, list[np.ndarray]] = {RIGHT: [], LEFT: []}
    seeds: dict[str, list] = {RIGHT: [], LEFT: []}
    for hand, job in plan.jobs.items():
        jobs[hand] = [job.keys] * repeats
        seeds[hand] = [job_seed(seed, 0, r, hand) for r in range(repeats)]
    paths: dict[str, list[list]] = {}
    run_batches(layout, policy, jobs, seeds, paths=paths)
    pts = []
    for hand, per_job in paths.items():
        for p in per_job:
            if p:
                a = np.array(p)[:, :2]
                pts.append(mirror_keyboard_xy(a) if hand == LEFT else a)
    return np.concatenate(pts)
