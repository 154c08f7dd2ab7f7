"""Gymnasium env over the batched typing task (the SB3 VecEnv view is in vkbd.train.vec_env).

## Actions (7, float32 in [-1, 1])
Control of the 7 joint motors in joint order (elevation plane, shoulder elevation, shoulder rotation,
elbow flexion, forearm rotation, wrist deviation, wrist flexion), perturbed by eq. (1). Instant motors
(the paper): the perturbed control times the peak torque is the torque. Second-order motors (default):
it is the excitation of a muscle-like activation filter whose output times the peak torque is the torque
(vkbd.model.actuator).

## Observation (float32), thorax frame (origin manubrium; x forward, y left, z up), metres/radians
Layout `v2` (41 values, the default) is the paper's Table 2 (layout `v1`, indices 0-23) plus what the
agent needs to see once the body has state of its own and targets differ in size:
| idx | quantity |
|---|---|
| 0-6 | joint positions (rad) |
| 7-13 | joint velocities (rad/s) x 0.1 |
| 14 | current curriculum tolerance on this keyboard (m) |
| 15-17 | fingertip position |
| 18-20 | centre of the target key (on the keyboard plane) |
| 21-23 | target - fingertip |
| 24-30 | motor activation per joint (torque / peak torque) |
| 31-37 | filter state before it, the slow part of the excitation (instant motors: the applied control) |
| 38 | armed: 1 if the next key contact registers (the fingertip has lifted off since the last hit) |
| 39-40 | half width and half height of the target key along the keyboard's x and y (m) x 10 |

## Reward (terms in `info`; vkbd.env.tasks)
Stage 1: -`distance_weight` x distance (m) every step, +`reach_bonus` on entering the tolerance sphere; both
measured from the fingertip centre to where it is when the fingertip touches the target key's centre.
Stage 2: `reward_step` every step; `reward_correct` for a hit whose key centre lies within the tolerance of
the target's centre, `reward_wrong` for any other hit or for no hit within the episode.
Both stages, with `effort_weight` > 0: -`effort_weight` x the sum of the squared commands every step
(`reward_effort`).

## Termination
Stage 1: the fingertip enters the sphere (terminated) or 3 s pass (truncated).
Stage 2: the first key hit or 3 s without one (both terminated; the latter counts as wrong). With
`episode_end` release the hit is paid and the next character becomes the target, but the episode
ends only when the fingertip is armed again (or, not released within 3 s, as wrong); with `phrase` a press
within a phrase is not terminal (the next character follows in the same episode).
An episode is one character; the arm is reset only when the phrase is finished. A terminated or truncated
step returns the terminal observation; the next target appears from the following reset or step.

## Arguments
`layout`, `condition` (`mid-air` | `surface`), `task` (TaskConfig: stage, noise, rewards), `corpus`
(stage-2 text), `seed`.

## Version history
- v1: observation `v2` (41 values), second-order muscle-like motors with their own motor noise
  (`MotorNoise.for_actuator("second-order")`, docs/environment.md), the literature's joint damping.
- v0: observation `v1` (the paper's 24 values), instant torque motors with the paper-style noise, the first
  policies' joint damping.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from vkbd.env.core import TaskConfig, TypingBatch, obs_size
from vkbd.env.curriculum import Curriculum, stage1_curriculum, stage2_curriculum
from vkbd.env.stimuli import CorpusPassages, RandomKeys, load_corpus
from vkbd.layout.schema import Layout
from vkbd.model import constants as C

ENV_ID = "vkbd/Typing-v1"  # bumped when observation, motors or noise change (see Version history)


def observation_space(task: TaskConfig | None = None) -> gym.spaces.Box:
    return gym.spaces.Box(-np.inf, np.inf, shape=(obs_size(task or TaskConfig()),), dtype=np.float32)


def action_space() -> gym.spaces.Box:
    return gym.spaces.Box(-1.0, 1.0, shape=(C.N_JOINTS,), dtype=np.float32)


def make_curriculum(layout: Layout, stage: int) -> Curriculum:
    key_radius = min(k.radius_m for k in layout.keys if k.label != "space")
    cfg = stage1_curriculum(key_radius) if stage == 1 else stage2_curriculum(layout.min_center_distance())
    return Curriculum(cfg)


def make_stimuli(layout: Layout, stage: int, corpus: str | None = None, passage_chars=(20, 100)):
    if stage == 1:
        return RandomKeys(layout)
    return CorpusPassages(layout, load_corpus(corpus, layout), length=tuple(passage_chars))


def make_batch(layout: Layout, condition: str, n: int, task: TaskConfig, corpus: str | None = None,
               curriculum: Curriculum | None = None, seed: int = 0, arm=None) -> TypingBatch:
    return TypingBatch(layout, condition, n, task, make_stimuli(layout, task.stage, corpus, task.passage_chars),
                       curriculum or make_curriculum(layout, task.stage), seed=seed, arm=arm)


def make_pointing_batch(layout: Layout, condition: str, n: int, task: TaskConfig,
                        curriculum: Curriculum | None = None, seed: int = 0, arm=None) -> TypingBatch:
    """The pointing lab on `layout`'s plane and press rule: reciprocal taps between two round targets
    (vkbd.env.pointing), in both stages."""
    from vkbd.env.pointing import Alternating, lab_curriculum, lab_keyboards

    reference, keyboards = lab_keyboards(layout)
    return TypingBatch(reference, condition, n, task, Alternating(), curriculum or lab_curriculum(reference, task.stage),
                       seed=seed, arm=arm, keyboards=keyboards)


class TypingEnv(gym.Env):
    """One arm typing; `reset()` continues the phrase unless it is finished or a seed is given."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, layout: Layout | None = None, condition: str = "mid-air", task: TaskConfig | None = None,
                 corpus: str | None = None, render_mode: str | None = None):
        from vkbd.layout import default_layout

        self.layout = layout or default_layout()
        self.task = task or TaskConfig()
        self.batch = make_batch(self.layout, condition, 1, self.task, corpus)
        self.observation_space = observation_space(self.task)
        self.action_space = action_space()
        self.render_mode = render_mode
        self._started = False
        self._renderer = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        b = self.batch
        if seed is not None:
            b.seed(seed)
        s = b.state[0]
        if seed is not None or not self._started or s.sequence is None or (options or {}).get("new_phrase"):
            b.begin_phrase(0)
            self._started = True
        return b.observe(0), {"target": b.layout.keys[b.target(0)].label}

    def step(self, action):
        r, term, trunc, infos, _ = self.batch.step(np.asarray(action, dtype=float)[None])
        info = infos[0]
        if "hit" in info:
            h = info["hit"]
            info["hit"] = {"key": self.layout.keys[h.key].label if h.key >= 0 else None, "x_m": float(h.xy[0]), "y_m": float(h.xy[1]),
                           "t_s": h.t_s, "correct": h.correct}
        # An ended episode returns its terminal state; the next target shows from the next reset/step on.
        obs = info["terminal_observation"] if "terminal_observation" in info else self.batch.observe(0)
        return obs, float(r[0]), bool(term[0]), bool(trunc[0]), info

    def render(self):
        import mujoco

        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.batch.model, 240, 320)
        self._renderer.update_scene(self.batch.datas[0], camera="overview")
        return self._renderer.render()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def register() -> None:
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="vkbd.env.typing_env:TypingEnv")
