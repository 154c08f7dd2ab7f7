"""What about a phrase start makes a policy miss? One keystroke in the middle of a phrase, with parts of the
arm's state replaced by what a phrase start has.

    python benchmarks/start_state.py [--policy DIR] [--condition mid-air] [--limit 120] [--seed 3]

The right hand types its share of the first `--limit` MacKenzie & Soukoreff phrases (the built-in phrases
without ../shared); each job that has at least four characters is typed as `vkbd simulate` types it, with
no lead-in press, until its third character becomes the target. There the state is changed, by variant:

- as typed: nothing (a mid-phrase keystroke)
- still: joint velocities zeroed
- rest: motor state (excitation and activation) zeroed, as at a reset
- still+rest: both
- reset pose: still+rest, and the joints moved to the reset posture (the ready pose, 5 cm above the
  keyboard's centre, with the reset's 5 degree joint noise)
- reset pose, held: the same, with the motors holding it against gravity (`start_motor` hold)
- reset posture, low: still+rest, and the joints moved to the reset posture solved 12 mm above the centre

Prints, per variant, the share of those third characters pressed on their key, their median movement
time and the fingertip's median height above the keys when the change was made (one line per variant,
`variant=... correct=...`); then the joint angles of the mid-phrase postures (mean and sd) beside the
reset posture.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import mujoco
import numpy as np
import torch

from vkbd.env.core import TypingBatch
from vkbd.env.stimuli import JobQueue
from vkbd.layout import default_layout
from vkbd.model.ik import READY_SEED_DEG, solve_fingertip
from vkbd.paths import shipped_policy_dir
from vkbd.policy.io import load_policy
from vkbd.simulate.engine import _fixed_curriculum, job_seed, policy_task
from vkbd.simulate.hands import RIGHT, plan_jobs
from vkbd.simulate.phrases import BUILTIN_PHRASES, read_phrases

SHARED = Path(__file__).resolve().parents[2] / "shared" / "phrases" / "mackenzie-soukoreff-500.txt"

POSITION = 2  # the third character of a hand's job
VARIANTS = {
    "as typed": set(),
    "still": {"still"},
    "rest": {"rest"},
    "still+rest": {"still", "rest"},
    "reset pose": {"still", "rest", "pose"},
    "reset pose, held": {"still", "rest", "pose", "hold"},
    "reset posture, low": {"still", "rest", "low"},
}


def phrases(limit: int, layout) -> list[str]:
    source = SHARED if SHARED.is_file() else BUILTIN_PHRASES
    found, _, _ = read_phrases(source, layout, lowercase=True, skip_unsupported=True)
    return found[:limit]


def run(policy, layout, jobs, seeds, variant: set[str]):
    """(correct, movement time, tip height at the change, posture at the change) per job."""
    b = TypingBatch(layout, policy.condition, len(jobs), policy_task(policy), JobQueue(jobs, seeds),
                    _fixed_curriculum(0.0), arm=policy.arm())
    for i in range(b.n):
        b.begin_phrase(i)
    q_low, _ = solve_fingertip(b.model, b.index, layout.to_thorax([0.0, 0.0, 0.012]), np.radians(READY_SEED_DEG))
    lo, hi = b.index.joint_range.T
    changed = np.zeros(b.n, bool)
    done = np.zeros(b.n, bool)
    out: dict[int, tuple] = {}
    heights, postures = {}, {}
    n_act = policy.metadata.get("act_dim", 7)
    for _ in range(100_000):
        for i in np.flatnonzero(~changed):
            s, d = b.state[i], b.datas[i]
            if s.pos != POSITION or s.steps != 0:
                continue
            changed[i] = True
            postures[i] = d.qpos[b.index.joint_qpos].copy()
            if "still" in variant:
                d.qvel[:] = 0.0
            if "rest" in variant:
                b.activation[i] = b.excitation[i] = 0.0
            if "pose" in variant:
                noise = np.radians(5.0) * b.rngs[i].standard_normal(len(b.q_ready))
                d.qpos[b.index.joint_qpos] = np.clip(b.q_ready + noise, lo, hi)
            if "low" in variant:
                d.qpos[b.index.joint_qpos] = q_low
            mujoco.mj_forward(b.model, d)
            if "hold" in variant:
                b.hold_still(i)
            heights[i] = float(layout.to_keyboard(b.fingertip(i))[2])
        obs = b.observe_all()
        noise = np.stack([b.rngs[i].standard_normal(n_act) for i in range(b.n)]).astype(np.float32)
        actions = policy.actor.act(torch.from_numpy(obs), noise=torch.from_numpy(noise)).numpy()
        _, _, _, infos, _ = b.step(actions, active=~done)
        for i, info in enumerate(infos):
            if info.get("char_pos") == POSITION and "phrase_serial" in info and i not in out:
                hit = info.get("hit")
                out[i] = (hit is not None and hit.correct, info["episode_s"], heights[i], postures[i])
                done[i] = True
        if done.all():
            break
    return list(out.values()), np.degrees(b.q_ready)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", help="policy directory (default: the shipped policy of --condition)")
    ap.add_argument("--condition", default="mid-air", choices=["mid-air", "surface"])
    ap.add_argument("--limit", type=int, default=120)
    ap.add_argument("--seed", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(1)
    policy = load_policy(args.policy or shipped_policy_dir(args.condition), args.condition)
    layout = default_layout()
    jobs, seeds = [], []
    for k, phrase in enumerate(phrases(args.limit, layout)):
        job = plan_jobs(layout, phrase, 2).jobs.get(RIGHT)
        if job is not None and len(job.keys) > POSITION + 1:
            jobs.append(job.keys)
            seeds.append(job_seed(args.seed, k, 0, RIGHT))
    print(f"{policy.name}: character {POSITION + 1} of {len(jobs)} right-hand jobs, seed {args.seed}")
    typed_postures = ready = None
    for name, variant in VARIANTS.items():
        rows, ready = run(policy, layout, jobs, seeds, variant)
        correct = np.mean([r[0] for r in rows])
        print(f"variant={name!r:<22} correct={correct:6.1%}  movement_time={1000 * np.median([r[1] for r in rows]):.0f}ms"
              f"  fingertip_above_keys={1000 * np.median([r[2] for r in rows]):.0f}mm")
        if not variant:
            typed_postures = np.degrees(np.array([r[3] for r in rows]))
    print("  mid-phrase posture (deg):", np.round(typed_postures.mean(0)).astype(int).tolist(),
          "sd", np.round(typed_postures.std(0)).astype(int).tolist())
    print("  reset posture (deg):     ", np.round(ready).astype(int).tolist())


if __name__ == "__main__":
    main()
