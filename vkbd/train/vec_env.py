"""SB3's VecEnv over the batched typing task: N arms in one process, one Python call steps them all."""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from vkbd.env.core import TypingBatch
from vkbd.env.typing_env import action_space, observation_space


class TypingVecEnv(VecEnv):
    """No subprocesses or pickling: the batch is the vector of envs."""

    def __init__(self, batch: TypingBatch):
        self.batch = batch
        super().__init__(batch.n, observation_space(batch.task), action_space())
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
