"""Gymnasium env and SB3 VecEnv over the batched typing task.

## Actions (7, float32 in [-1, 1])
Nominal control of the 7 torque motors in joint order (elevation plane, shoulder elevation, shoulder
rotation, elbow flexion, forearm rotation, wrist deviation, wrist flexion). Perturbed by eq. (1),
multiplied by the peak torques (eq. 2, the actuators' gear).

## Observation (24, float32), thorax frame (origin manubrium; x forward, y left, z up), metres/radians
| idx | quantity |
|---|---|
| 0-6 | joint positions (rad) |
| 7-13 | joint velocities (rad/s) x 0.1 |
| 14 | current curriculum tolerance (m) |
| 15-17 | fingertip position |
| 18-20 | centre of the target key (on the keyboard plane) |
| 21-23 | target - fingertip |

## Reward (terms in `info`)
Stage 1: -`distance_weight` x distance(fingertip, target centre) (m) every step, +`reach_bonus` on entering the
tolerance sphere.
Stage 2: `reward_step` every step; `reward_correct` for a hit whose key centre lies within the tolerance of
the target's centre, `reward_wrong` for any other hit or for no hit within the episode.

## Termination
Stage 1: the fingertip enters the sphere (terminated) or 3 s pass (truncated).
Stage 2: the first key hit or 3 s without one (both terminated; the latter counts as wrong).
An episode is one character; the arm is reset only when the phrase is finished.

## Arguments
`layout`, `condition` (`mid-air` | `surface`), `task` (TaskConfig: stage, noise, rewards), `corpus`
(stage-2 text), `seed`.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from vkbd.env.core import OBS_SIZE, TaskConfig, TypingBatch
from vkbd.env.curriculum import Curriculum, stage1_curriculum, stage2_curriculum
from vkbd.env.stimuli import CorpusPassages, RandomKeys, load_corpus
from vkbd.layout.schema import Layout
from vkbd.model import constants as C

ENV_ID = "vkbd/Typing-v0"


def observation_space() -> gym.spaces.Box:
    return gym.spaces.Box(-np.inf, np.inf, shape=(OBS_SIZE,), dtype=np.float32)


def action_space() -> gym.spaces.Box:
    return gym.spaces.Box(-1.0, 1.0, shape=(C.N_JOINTS,), dtype=np.float32)


def make_curriculum(layout: Layout, stage: int) -> Curriculum:
    key_radius = min(k.radius_m for k in layout.keys if k.label != "space")
    cfg = stage1_curriculum(key_radius) if stage == 1 else stage2_curriculum(layout.min_center_distance())
    return Curriculum(cfg)


def make_stimuli(layout: Layout, stage: int, corpus: str | None = None):
    if stage == 1:
        return RandomKeys(layout)
    return CorpusPassages(layout, load_corpus(corpus, layout))


def make_batch(layout: Layout, condition: str, n: int, task: TaskConfig, corpus: str | None = None,
               curriculum: Curriculum | None = None, seed: int = 0, arm=None) -> TypingBatch:
    return TypingBatch(layout, condition, n, task, make_stimuli(layout, task.stage, corpus),
                       curriculum or make_curriculum(layout, task.stage), seed=seed, arm=arm)


class TypingEnv(gym.Env):
    """One arm typing; `reset()` continues the phrase unless it is finished or a seed is given."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, layout: Layout | None = None, condition: str = "mid-air", task: TaskConfig | None = None,
                 corpus: str | None = None, render_mode: str | None = None):
        from vkbd.layout import default_layout

        self.layout = layout or default_layout()
        self.task = task or TaskConfig()
        self.batch = make_batch(self.layout, condition, 1, self.task, corpus)
        self.observation_space = observation_space()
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
            info["hit"] = {"key": self.layout.keys[h.key].label, "x_m": float(h.xy[0]), "y_m": float(h.xy[1]),
                           "t_s": h.t_s, "correct": h.correct}
        # After the end of an episode the batch has moved to the next target; report the final obs.
        return self.batch.observe(0), float(r[0]), bool(term[0]), bool(trunc[0]), info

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


class TypingVecEnv(VecEnv):
    """N arms in one process: one Python call steps them all (no subprocess or pickling overhead)."""

    def __init__(self, batch: TypingBatch):
        self.batch = batch
        super().__init__(batch.n, observation_space(), action_space())
        self._actions = None
        self.render_mode = None

    def reset(self):
        for i in range(self.num_envs):
            self.batch.begin_phrase(i)
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return self.batch.observe_all()

    def step_async(self, actions):
        self._actions = actions

    def step_wait(self):
        r, term, trunc, infos, _ = self.batch.step(self._actions)
        obs = self.batch.observe_all()
        dones = term | trunc
        for i in np.flatnonzero(dones):
            infos[i].setdefault("terminal_observation", obs[i])  # set by the batch before the target moved on
            infos[i]["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
        return obs, r.astype(np.float32), dones, infos

    def close(self):
        pass

    def get_attr(self, attr_name, indices=None):
        return [getattr(self, attr_name, None) for _ in self._idx(indices)]

    def set_attr(self, attr_name, value, indices=None):
        setattr(self, attr_name, value)

    def env_method(self, method_name, *args, indices=None, **kwargs):
        return [None for _ in self._idx(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False for _ in self._idx(indices)]

    def seed(self, seed=None):
        if seed is not None:
            self.batch.seed(seed)
        return [seed] * self.num_envs

    def _idx(self, indices):
        if indices is None:
            return range(self.num_envs)
        return [indices] if isinstance(indices, int) else indices


def register() -> None:
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="vkbd.env.typing_env:TypingEnv")
