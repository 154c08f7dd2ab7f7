"""Batched typing task: N MjData of one compiled scene, stepped together.

The physics accessors (`fingertip`, `joint_state`, `scan_contacts`) are kept apart from the task
(`begin_phrase`, `observe`, `step`), as in dm_control's reacher. One class serves training (a
gymnasium env of batch 1, an SB3 VecEnv of batch N) and simulation, so what is simulated is exactly
what was trained.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import mujoco
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from vkbd.env.curriculum import Curriculum
from vkbd.env.noise import MotorNoise
from vkbd.layout.schema import Layout
from vkbd.model import constants as C
from vkbd.model.arm import ArmConfig
from vkbd.model.compile import Condition, SceneIndex, compile_model
from vkbd.model.ik import READY_SEED_DEG, solve_fingertip

OBS_SIZE = 24
QVEL_SCALE = 0.1  # joint velocities (rad/s) are multiplied by this in the observation
# Lift-off rule: after a hit, the arm must touch nothing AND the fingertip sphere must be this far above the
# keys before another hit can register. Without the margin a
# fingertip resting on a key chatters (contact lost and found within 2 ms) and every chatter was a "hit":
# the agent learned to buzz on keys (160 ms "IKIs"), and in the surface condition training collapsed.
LIFT_OFF_M = 0.005


class TaskConfig(BaseModel):
    """Everything that defines the MDP apart from the layout and the arm."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    stage: Literal[1, 2] = 1
    control_dt_s: float = Field(0.02, gt=0, description="control period: 50 Hz; hits are timed per 2 ms physics step")
    episode_s: float = Field(3.0, gt=0)
    noise: MotorNoise = MotorNoise()
    distance_weight: float = 10.0  # stage 1: every step pays -distance_weight * distance (m)
    reach_bonus: float = 1.0  # stage 1, on entering the target sphere
    reward_correct: float = 10.0  # stage 2
    reward_wrong: float = -1.0
    reward_step: float = -0.1
    ready_height_m: float = Field(0.05, description="the arm starts with the fingertip this far above the keyboard centre")
    reset_noise_deg: float = 5.0


@dataclass
class Hit:
    env: int
    key: int  # index into layout.keys
    target: int
    xy: np.ndarray  # touch point, keyboard frame (m)
    t_s: float  # time since the episode (this character) began
    correct: bool


@dataclass
class _EnvState:
    sequence: np.ndarray | None = None  # key indices of the phrase being typed
    pos: int = 0  # index of the current target within the phrase
    steps: int = 0  # control steps in this episode
    armed: bool = True  # may a new hit register? (lift-off rule)
    finished: bool = False  # no more phrases (simulation)
    serial: int = -1  # how many phrases this batch had begun before this one (which job a slot types)
    extra: dict = field(default_factory=dict)


class TypingBatch:
    def __init__(self, layout: Layout, condition: Condition, n: int, task: TaskConfig, stimuli,
                 curriculum: Curriculum, seed: int = 0, arm: ArmConfig | None = None):
        self.layout, self.condition, self.n, self.task = layout, condition, n, task
        self.stimuli, self.curriculum = stimuli, curriculum
        self.model = compile_model(layout, condition, arm)
        self.index = SceneIndex.of(self.model, layout)
        self.datas = [mujoco.MjData(self.model) for _ in range(n)]
        self.state = [_EnvState() for _ in range(n)]
        self.rng = np.random.default_rng(seed)
        self.substeps = max(1, int(round(task.control_dt_s / self.model.opt.timestep)))
        self.max_steps = int(round(task.episode_s / task.control_dt_s))
        self.key_centers = layout.centers()
        self.key_pos = layout.to_thorax(self.key_centers)  # key centres on the plane, thorax frame
        self.R = layout.rotation()
        self.origin = np.asarray(layout.pose.position_m)
        self.peak = np.asarray(C.PEAK_TORQUES)
        self.q_ready, _ = solve_fingertip(self.model, self.index, layout.to_thorax([0.0, 0.0, task.ready_height_m]),
                                          np.radians(READY_SEED_DEG))
        self.total_steps = 0
        self.phrases_begun = 0

    # ---- physics accessors ----------------------------------------------------------------
    def fingertip(self, i: int) -> np.ndarray:
        return self.datas[i].site_xpos[self.index.fingertip_site]

    def joint_state(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        d = self.datas[i]
        return d.qpos[self.index.joint_qpos], d.qvel[self.index.joint_dof]

    def scan_contacts(self, d: mujoco.MjData) -> tuple[bool, int, np.ndarray | None]:
        """(arm touches the keyboard at all, key index of the deepest arm-key contact or -1, its point)."""
        n = d.ncon
        if n == 0:
            return False, -1, None
        geom = d.contact.geom[:n]
        arm = self.index.geom_is_arm[geom]
        kb = self.index.geom_is_keyboard[geom]
        pair = (arm[:, 0] & kb[:, 1]) | (arm[:, 1] & kb[:, 0])
        if not pair.any():
            return False, -1, None
        keys = np.maximum(self.index.geom_key[geom[:, 0]], self.index.geom_key[geom[:, 1]])
        on_key = pair & (keys >= 0)
        if not on_key.any():
            return True, -1, None
        dist = np.where(on_key, d.contact.dist[:n], np.inf)
        j = int(np.argmin(dist))
        return True, int(keys[j]), d.contact.pos[j].copy()

    def register_contacts(self, i: int, t_s: float) -> Hit | None:
        """Lift-off rule: a key contact is a hit only if the arm had left the keyboard since the last hit.

        Arm geoms collide with keyboard geoms only, so `ncon == 0` means the arm touches nothing; the
        contact list is read only when a hit can register.
        """
        s, d = self.state[i], self.datas[i]
        if not s.armed:
            if d.ncon == 0:
                s.armed = self.clear_of_keyboard(d)
            return None
        if d.ncon == 0:
            return None
        _, key, point = self.scan_contacts(d)
        if key < 0:
            return None  # touching only the surface slab
        s.armed = False
        target = self.target(i)
        xy = ((point - self.origin) @ self.R)[:2]
        dist = np.linalg.norm(self.key_centers[key] - self.key_centers[target])
        return Hit(i, key, target, xy, t_s, bool(dist <= self.curriculum.tolerance + 1e-9))

    def clear_of_keyboard(self, d: mujoco.MjData) -> bool:
        """Is the fingertip sphere at least LIFT_OFF_M above the key tops, on the user's side?

        Only from there does a new press count: a mid-air fingertip that went through the keyboard must
        come back up through it (no hit) before it can type again, as with a real virtual keyboard, which
        registers keys pressed from the front. (Counting exits below, agents typed on the way up and down.)
        """
        h = float((d.site_xpos[self.index.fingertip_site] - self.origin) @ self.R[:, 2])
        return h > C.FINGERTIP_RADIUS_M + LIFT_OFF_M

    def reset_arm(self, i: int, tries: int = 20) -> None:
        """Ready pose plus joint noise, redrawn until the arm is clear of the keyboard (armed): a start in
        contact, or within the lift-off clearance, would silently swallow the phrase's first hits, since
        the policy cannot see that it must lift off first (14 % of draws on the default keyboard)."""
        d = self.datas[i]
        lo, hi = self.index.joint_range.T
        for attempt in range(tries + 1):
            mujoco.mj_resetData(self.model, d)
            noise = np.radians(self.task.reset_noise_deg) * self.rng.standard_normal(C.N_JOINTS)
            d.qpos[self.index.joint_qpos] = np.clip(self.q_ready + (noise if attempt < tries else 0.0), lo, hi)
            mujoco.mj_forward(self.model, d)
            self.state[i].armed = not self.scan_contacts(d)[0] and self.clear_of_keyboard(d)
            if self.state[i].armed:
                return

    # ---- task -------------------------------------------------------------------------------
    def target(self, i: int) -> int:
        s = self.state[i]
        return int(s.sequence[s.pos]) if s.sequence is not None else 0

    def begin_phrase(self, i: int) -> bool:
        """Reset the arm and draw the next phrase; False when the stimulus source is exhausted."""
        seq = self.stimuli.sample(self.rng, slot=i)
        s = self.state[i]
        if seq is None or len(seq) == 0:
            s.finished, s.sequence = True, None
            return False
        s.sequence, s.pos, s.steps, s.finished = np.asarray(seq), 0, 0, False
        s.serial, self.phrases_begun = self.phrases_begun, self.phrases_begun + 1
        self.reset_arm(i)
        return True

    def observe(self, i: int) -> np.ndarray:
        q, qd = self.joint_state(i)
        tip = self.fingertip(i)
        tgt = self.key_pos[self.target(i)]
        return np.concatenate([q, qd * QVEL_SCALE, [self.curriculum.tolerance], tip, tgt, tgt - tip]).astype(np.float32)

    def observe_all(self) -> np.ndarray:
        """All N observations at once (same values as `observe(i)`, a few times faster)."""
        qa, da, site = self.index.joint_qpos, self.index.joint_dof, self.index.fingertip_site
        q = np.stack([d.qpos for d in self.datas])[:, qa]
        qd = np.stack([d.qvel for d in self.datas])[:, da]
        tip = np.stack([d.site_xpos[site] for d in self.datas])
        tgt = self.key_pos[[self.target(i) for i in range(self.n)]]
        tol = np.full((self.n, 1), self.curriculum.tolerance)
        return np.concatenate([q, qd * QVEL_SCALE, tol, tip, tgt, tgt - tip], axis=1).astype(np.float32)

    def seed(self, seed: int) -> None:
        """Start over: same seed, same episodes (and the same phrase serial numbers)."""
        self.rng = np.random.default_rng(seed)
        self.phrases_begun = 0

    def step(self, actions: np.ndarray, active: np.ndarray | None = None):
        """One control step for every (active) env. Returns reward, terminated, truncated, infos, hits.

        Episodes are single target characters; when one ends the next character of the phrase becomes
        the target without resetting the arm; at the end of a phrase the arm is reset with a new phrase.
        """
        n, task = self.n, self.task
        reward = np.zeros(n)
        terminated = np.zeros(n, dtype=bool)
        truncated = np.zeros(n, dtype=bool)
        infos: list[dict] = [{} for _ in range(n)]
        hits: list[Hit] = []
        tol = self.curriculum.tolerance
        # motor noise for the whole batch in one draw (rows of inactive envs are drawn and unused)
        perturbed = task.noise.perturb(np.asarray(actions, dtype=float).reshape(n, -1), self.rng)
        for i in range(n):
            if active is not None and not active[i]:
                continue
            s, d = self.state[i], self.datas[i]
            if s.finished:
                continue
            d.ctrl[:] = perturbed[i]
            target = self.target(i)
            hit: Hit | None = None
            for sub in range(self.substeps):
                mujoco.mj_step(self.model, d)
                if d.ncon == 0 and s.armed:  # fast path: nothing touches anything, nothing to re-arm
                    continue
                h = self.register_contacts(i, (s.steps * self.substeps + sub + 1) * self.model.opt.timestep)
                if h is not None and hit is None:
                    hit = h
                if hit is not None and task.stage == 2:
                    break  # the first hit ends the episode
            s.steps += 1
            if not np.all(np.isfinite(d.qacc)):
                # Unstable physics must never poison the replay buffer: restart the phrase.
                infos[i]["unstable"] = True
                truncated[i] = True
                self.begin_phrase(i)
                continue
            info = infos[i]
            if hit is not None:
                hits.append(hit)
                info["hit"] = hit
            if task.stage == 1:
                dist = float(np.linalg.norm(self.key_pos[target] - self.fingertip(i)))
                reached = dist < tol
                r_dist = -task.distance_weight * dist
                reward[i] = r_dist + (task.reach_bonus if reached else 0.0)
                info.update(distance=dist, reward_distance=r_dist, reward_bonus=task.reach_bonus if reached else 0.0)
                done = reached
                success = reached
            else:
                r_hit = 0.0
                if hit is not None:
                    r_hit = task.reward_correct if hit.correct else task.reward_wrong
                elif s.steps >= self.max_steps:
                    r_hit = task.reward_wrong  # no hit within the time limit counts as wrong
                reward[i] = task.reward_step + r_hit
                info.update(reward_step=task.reward_step, reward_hit=r_hit)
                done = hit is not None
                success = hit is not None and hit.correct
            timeout = not done and s.steps >= self.max_steps
            if done or timeout:
                # Stage 2: no hit within the time limit *is* a wrong hit, a terminal outcome. Bootstrapping
                # through it (a plain time-limit truncation) let SAC's critic drift upwards without bound in
                # the hit-free states a degrading policy visits (measured: Q ~ +30 with 0.5 % success).
                stage2_timeout = timeout and task.stage == 2
                terminated[i] = done or stage2_timeout
                truncated[i] = timeout and not stage2_timeout
                self.curriculum.record(success)
                info["episode_success"] = success
                info["episode_steps"] = s.steps
                info["terminal_observation"] = self.observe(i)  # before the target moves on
                info["phrase_serial"], info["char_pos"] = s.serial, s.pos
                info["episode_s"] = hit.t_s if hit is not None else s.steps * task.control_dt_s
                s.pos += 1
                s.steps = 0
                if s.pos >= len(s.sequence):
                    info["phrase_done"] = True
                    self.begin_phrase(i)
        self.total_steps += int(n if active is None else np.count_nonzero(active))
        return reward, terminated, truncated, infos, hits
