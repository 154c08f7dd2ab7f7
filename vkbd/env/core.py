"""Batched typing task: N MjData of one scene (or of several keyboard geometries), stepped together.

The physics accessors (`fingertip`, `joint_state`, `actuate`) are kept apart from the tasks
(`vkbd.env.tasks`: reach and hit, each with its reward and outcome) and from the keyboard's press detection
(`vkbd.env.press`, declared by the layout); `step` only orchestrates, as in dm_control's reacher. One class serves training (a gymnasium env of batch 1, an SB3 VecEnv of batch N)
and simulation, so what is simulated is exactly what was trained.

Randomness: each slot has its own generator. A stimulus source may give a job its own seed (simulation:
from seed, phrase and repeat), so what happens to a phrase does not depend on its neighbours in the batch.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import mujoco
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from vkbd.env.curriculum import Curriculum
from vkbd.env.noise import HeldNoise, MotorNoise
from vkbd.env.press import Keypad, PressState
from vkbd.env.tasks import HitTask, Outcome, ReachTask
from vkbd.layout.schema import Layout
from vkbd.model import constants as C
from vkbd.model.actuator import ActivationFilter
from vkbd.model.arm import ArmConfig
from vkbd.model.compile import Condition, SceneIndex, compile_model
from vkbd.model.ik import READY_SEED_DEG, solve_fingertip

ObsLayout = Literal["v1", "v2"]
OBS_SIZES: dict[str, int] = {"v1": 24, "v2": 41}  # v1: the paper's Table 2; v2 adds actuator, armed, key size
OBS_SIZE = OBS_SIZES["v2"]

QVEL_SCALE = 0.1  # joint velocities (rad/s) are multiplied by this in the observation
HALF_EXTENT_SCALE = 10.0  # target half-extents (m) are multiplied by this in the observation


def _generator(seed: tuple[int, ...]) -> np.random.Generator:
    """`np.random.default_rng(seed)` for a tuple of ints, the same stream at half the cost (one per
    character typed)."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))


def obs_size(task: "TaskConfig") -> int:
    """The observation's length: its layout's values, then the efference copies of the last commands."""
    return OBS_SIZES[task.obs_layout] + C.N_JOINTS * task.efference_steps


def check_passage_chars(v: tuple[int, int]) -> tuple[int, int]:
    """A (MIN, MAX) passage length range: 1 <= MIN <= MAX."""
    if v[0] < 1:
        raise ValueError("expected MIN >= 1")
    if v[0] > v[1]:
        raise ValueError("expected MIN <= MAX")
    return v


class TaskConfig(BaseModel):
    """Everything that defines the MDP apart from the layout and the arm."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    stage: Literal[1, 2] = 1
    control_dt_s: float = Field(0.02, gt=0, description="control period: 50 Hz; hits are timed per 2 ms physics step")
    episode_s: float = Field(3.0, gt=0)
    noise: MotorNoise = Field(default_factory=MotorNoise)
    distance_weight: float = 10.0  # stage 1: every step pays -distance_weight * distance (m)
    reach_bonus: float = 1.0  # stage 1, on entering the target sphere
    reward_correct: float = 10.0  # stage 2
    reward_wrong: float = -1.0
    reward_step: float = Field(-0.1, description="stage 2: paid every control step (the pressure to be fast)")
    effort_weight: float = Field(0.0, ge=0, description=(
        "both stages: -effort_weight x the sum of the squared commands (the actions, clipped to [-1, 1]) "
        "paid every control step, User-in-the-Box's neural effort cost (its default weight 1e-4); 0: none "
        "(the paper's reward, every earlier policy)"))
    ready_height_m: float = Field(0.05, description="the arm starts with the fingertip this far above the keyboard centre")
    reset_noise_deg: float = 5.0
    start_motor: Literal["rest", "hold"] = Field("rest", description=(
        "second-order motors at a phrase start near the ready pose. rest: zero activation, so the arm "
        "starts falling (what the shipped policies trained with); hold: the activation that holds the start "
        "posture still against gravity, as a person's raised arm before typing (docs/decisions.md)"))
    count_misses: bool = Field(False, description=(
        "a press outside every key ends the episode as an error, as a miss in ISO 9241-9 pointing (the "
        "pointing lab); typing: it types nothing and only costs time"))
    reset_spread: float = Field(0.0, ge=0, le=1, description=(
        "share of phrases that start from a posture drawn uniformly over the joint ranges with motor "
        "states drawn over their range (training: the agent learns to recover from anywhere)"))
    episode_end: Literal["press", "release", "phrase"] = Field("press", description=(
        "stage 2, training: what ends an episode. press: each press (the paper); release: the fingertip "
        "armed again after a press, the next target already shown, so what the arm does after a press "
        "costs time in the episode that made it; phrase: a press within a phrase is not terminal, so the "
        "value of what follows a press (the next characters) reaches back to it"))
    passage_chars: tuple[int, int] = Field((20, 100), description=(
        "stage 2: the length range (characters) of the corpus passages typed from one start; the paper's "
        "20-100, or a simulated hand's share of a phrase, so that phrase starts come as often as in use"))
    sensory_delay_s: tuple[float, float] = Field((0.0, 0.0), description=(
        "(proprioception, vision): how late the joint angles and velocities, and the fingertip's position, "
        "reach the policy, in whole control steps; the target, the motors' state (an efference copy) and "
        "the lift-off state are current. (0, 0): the paper's agent, which senses its arm at once"))
    efference_steps: int = Field(0, ge=0, description=(
        "how many of its last control steps' commands (actions, before the motor noise) the policy sees "
        "beside its senses: the efference copies a forward model predicts the delayed senses forward with. "
        "With a sensory delay of N control steps, the last N commands make the delayed state Markov again "
        "(the augmented state of Katsikopoulos & Engelbrecht 2003). 0: none (every earlier policy)"))
    target_size: Literal["drawn", "zone"] = Field("drawn", description=(
        "the target size the policy is shown: the drawn key's half-extents (what every earlier policy "
        "trained with), or those of the zone the keyboard accepts, the key's cell on a keyboard whose "
        "press rule gives each key its cell (the same as drawn on any other)"))
    obs_layout: ObsLayout = "v2"
    # Keyboard geometries drawn per phrase, as (pitch scale, key size scale) pairs relative to the layout:
    # key centres scale by the first, key outlines by the second. ((1, 1),): the layout as it is.
    keyboard_scales: tuple[tuple[float, float], ...] = ((1.0, 1.0),)

    _passage_range = field_validator("passage_chars")(lambda cls, v: check_passage_chars(v))

    @field_validator("sensory_delay_s")
    @classmethod
    def _non_negative_delays(cls, v):
        if min(v) < 0:
            raise ValueError("delays must be >= 0")
        return v

    def make_task(self) -> ReachTask | HitTask:
        if self.stage == 1:
            return ReachTask(self.distance_weight, self.reach_bonus)
        return HitTask(self.reward_step, self.reward_correct, self.reward_wrong)


class _Views(NamedTuple):
    """Arrays of one arm's MjData that the hot path reads and writes, made once (each attribute read of an
    MjData makes a new array object)."""

    qpos: np.ndarray
    qvel: np.ndarray
    fingertip: np.ndarray  # the fingertip site's position, thorax frame
    ctrl: np.ndarray
    sensordata: np.ndarray
    qacc: np.ndarray

    @classmethod
    def of(cls, d: mujoco.MjData, fingertip_site: int) -> "_Views":
        return cls(d.qpos, d.qvel, d.site_xpos[fingertip_site], d.ctrl, d.sensordata, d.qacc)


@dataclass
class Hit:
    env: int
    key: int  # index into layout.keys
    target: int
    xy: np.ndarray  # touch point, keyboard frame (m)
    t_s: float  # time since the episode (this character) began
    correct: bool


@dataclass
class Job:
    """A sequence of key indices to type; `seed` (if any) reseeds the slot that types it."""

    keys: np.ndarray
    seed: int | tuple[int, ...] | None = None


@dataclass
class Keyboard:
    """One keyboard geometry of the batch, compiled, with what the hot path needs precomputed."""

    layout: Layout
    model: mujoco.MjModel
    index: SceneIndex
    keypad: Keypad  # how a press registers on this geometry
    key_pos: np.ndarray  # key centres on the plane, thorax frame
    reach_pos: np.ndarray  # where the fingertip centre is when the fingertip sphere touches a key centre
    key_centers: np.ndarray  # keyboard frame (m)
    half_extents: np.ndarray  # (n_keys, 2), m: the target size the policy is shown (TaskConfig.target_size)
    size_scale: float  # of the key outlines, relative to the base layout
    pitch_scale: float


@dataclass
class _EnvState:
    sequence: np.ndarray | None = None  # key indices of the phrase being typed
    pos: int = 0  # index of the current target within the phrase
    steps: int = 0  # control steps in this episode
    press: PressState = field(default_factory=PressState)  # may a new hit register? (lift-off rule)
    finished: bool = False  # no more phrases (simulation)
    serial: int = -1  # how many phrases this batch had begun before this one (which job a slot types)
    keyboard: int = 0  # index into TypingBatch.keyboards
    releasing: bool = False  # episode_end release: pressed, the episode waits for the release
    pressed_correct: bool = False  # ... and whether that press was correct
    seed: tuple[int, ...] | None = None  # the job's seed: each character's draws start from (seed, position)
    extra: dict = field(default_factory=dict)

    @property
    def armed(self) -> bool:
        return self.press.armed

    @armed.setter
    def armed(self, value: bool) -> None:
        self.press.armed = bool(value)


class TypingBatch:
    def __init__(self, layout: Layout, condition: Condition, n: int, task: TaskConfig, stimuli,
                 curriculum: Curriculum, seed: int = 0, arm: ArmConfig | None = None,
                 keyboards: list[tuple[Layout, float, float]] | None = None):
        """`keyboards`: the geometries drawn per phrase as (layout, size scale, pitch scale), with the keys
        in `layout`'s order (the pointing lab); default: `task.keyboard_scales` applied to `layout`."""
        self.layout, self.condition, self.n, self.task = layout, condition, n, task
        self.arm = arm or ArmConfig()
        self.stimuli, self.curriculum = stimuli, curriculum
        self.task_rules = task.make_task()
        if keyboards is None:
            keyboards = [(layout.resized(size_scale=size, pitch_scale=pitch), size, pitch)
                         for pitch, size in task.keyboard_scales]
        self.keyboards = [self._keyboard(lay, size, pitch) for lay, size, pitch in keyboards]
        self.model = self.keyboards[0].model
        self.index = self.keyboards[0].index
        self.datas = [mujoco.MjData(self.model) for _ in range(n)]
        self._views = [_Views.of(d, self.index.fingertip_site) for d in self.datas]
        self.state = [_EnvState() for _ in range(n)]
        # what the observations gather per slot, stacked over the keyboards (whose keys all come in one order)
        self._key_pos = np.stack([kb.key_pos for kb in self.keyboards])
        self._shown_half = np.stack([kb.half_extents for kb in self.keyboards])
        # what `tolerance` scales the curriculum's by on each keyboard
        self._tolerance_scale = np.array([kb.size_scale if task.stage == 1 else kb.pitch_scale for kb in self.keyboards])
        self.terminal_observations = True  # into each ended episode's info (a learner needs them, simulation not)
        self.seed(seed)
        self.substeps = max(1, int(round(task.control_dt_s / self.model.opt.timestep)))
        self.max_steps = int(round(task.episode_s / task.control_dt_s))
        self.R = layout.rotation()
        self.origin = np.asarray(layout.pose.position_m)
        self.noise = HeldNoise(n, C.N_JOINTS, task.noise.hold_steps(self.model.opt.timestep))
        self.second_order = self.arm.motor.actuator == "second-order"
        self.filter = ActivationFilter(self.arm.motor, self.model.opt.timestep, self.substeps)
        self.excitation = np.zeros((n, C.N_JOINTS))  # filter state 1 (instant motors: the applied control)
        self.activation = np.zeros((n, C.N_JOINTS))  # filter state 2: the torque fraction the motors apply
        # each slot's last control period: the motor state it began with, its excitations, its activations
        self.period_start = np.zeros((n, 2, C.N_JOINTS))
        self.period_excitation = np.zeros((n, self.substeps, C.N_JOINTS))
        self.period_activation = np.zeros((n, self.substeps, C.N_JOINTS))
        self.physics_steps = 0  # mj_step calls so far (benchmarks/simulate_throughput.py)
        # what the policy senses of each arm, one entry per control step, as long as the delays need
        self.delay_steps = tuple(int(round(d / task.control_dt_s)) for d in task.sensory_delay_s)
        self._sensed = [deque(maxlen=max(self.delay_steps) + 1) for _ in range(n)] if max(self.delay_steps) else None
        self.commands = np.zeros((n, task.efference_steps, C.N_JOINTS))  # the last commands, oldest first
        self.q_ready, _ = solve_fingertip(self.model, self.index, layout.to_thorax([0.0, 0.0, task.ready_height_m]),
                                          np.radians(READY_SEED_DEG))

    def _keyboard(self, layout: Layout, size_scale: float, pitch_scale: float) -> Keyboard:
        model = compile_model(layout, self.condition, self.arm)
        centers = layout.centers()
        key_pos = layout.to_thorax(centers)
        reach_pos = key_pos + C.FINGERTIP_RADIUS_M * layout.rotation()[:, 2]
        index = SceneIndex.of(model, layout)
        keypad = Keypad(layout, index)
        shown = layout.half_extents() + (keypad.margin if self.task.target_size == "zone" else 0.0)
        return Keyboard(layout, model, index, keypad, key_pos, reach_pos, centers, shown, size_scale, pitch_scale)

    # ---- physics accessors ----------------------------------------------------------------
    def fingertip(self, i: int) -> np.ndarray:
        return self._views[i].fingertip

    def joint_state(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        d = self.datas[i]
        return d.qpos[self.index.joint_qpos], d.qvel[self.index.joint_dof]

    def keyboard_of(self, i: int) -> Keyboard:
        return self.keyboards[self.state[i].keyboard]

    def register_contacts(self, i: int, t_s: float) -> Hit | None:
        """After a physics step: the hit the keyboard registers for slot i, if any (its press rule)."""
        s, d = self.state[i], self.datas[i]
        kb = self.keyboards[s.keyboard]
        press = kb.keypad.step(s.press, d)
        if press is None or (press.key < 0 and not self.task.count_misses):
            return None  # nothing pressed, or a press that types nothing (on a keyboard: a retry costs time)
        if press.key < 0:  # a miss counts as correct only while the tolerance reaches from the target to it
            dist = np.linalg.norm(press.point - kb.key_centers[self.target(i)])
            return Hit(i, -1, self.target(i), press.point, t_s, bool(dist <= self.tolerance(i) + 1e-9))
        target = self.target(i)
        dist = np.linalg.norm(kb.key_centers[press.key] - kb.key_centers[target])
        return Hit(i, press.key, target, press.point, t_s, bool(dist <= self.tolerance(i) + 1e-9))

    def reset_arm(self, i: int, tries: int = 20) -> None:
        """Ready pose plus joint noise (or, for a `reset_spread` share of phrases in training, a posture and
        motor state drawn over their whole ranges), redrawn until the fingertip is clear of the keyboard on
        the user's side and the arm touches nothing (armed): a start in contact would silently swallow the
        phrase's first hits, and a hand under a desk or behind the keys cannot come back within a phrase."""
        d = self.datas[i]
        kb = self.keyboards[self.state[i].keyboard]
        lo, hi = self.index.joint_range.T
        rng = self.rngs[i]
        spread = self.task.reset_spread > 0 and rng.random() < self.task.reset_spread
        self.noise.restart(i)
        for attempt in range(tries + 1):
            mujoco.mj_resetData(kb.model, d)
            self.excitation[i] = 0.0
            self.activation[i] = 0.0
            if spread and attempt < tries:
                d.qpos[self.index.joint_qpos] = rng.uniform(lo, hi)
                if self.second_order:
                    self.excitation[i], self.activation[i] = rng.uniform(-1.0, 1.0, (2, C.N_JOINTS))
            else:
                noise = np.radians(self.task.reset_noise_deg) * rng.standard_normal(C.N_JOINTS)
                d.qpos[self.index.joint_qpos] = np.clip(self.q_ready + (noise if attempt < tries else 0.0), lo, hi)
            mujoco.mj_forward(kb.model, d)
            self.commands[i] = 0.0
            self.state[i].press = PressState(armed=kb.keypad.ready(d))
            if self.state[i].armed:
                if not (spread and attempt < tries) and self.task.start_motor == "hold":
                    self.hold_still(i)
                break
        self.sense(i, restart=True)

    def sense(self, i: int, restart: bool = False) -> None:
        """Record what slot i's arm is now, for observations with a sensory delay (a restart forgets the
        past: until the delay has passed, the arm is sensed as it started)."""
        if self._sensed is None:
            return
        if restart:
            self._sensed[i].clear()
        q, qd = self.joint_state(i)
        self._sensed[i].append((q.copy(), qd.copy(), self.fingertip(i).copy()))

    def hold_still(self, i: int) -> None:
        """Set slot i's motor state to the activation that holds its posture at rest (inverse dynamics
        with zero velocity and acceleration, clipped to the motors' range). Instant motors have no state."""
        if not self.second_order:
            return
        d, model = self.datas[i], self.keyboards[self.state[i].keyboard].model
        d.qvel[:] = 0.0
        d.qacc[:] = 0.0
        mujoco.mj_inverse(model, d)
        torque = d.qfrc_inverse[self.index.joint_dof]
        self.excitation[i] = self.activation[i] = np.clip(torque / model.actuator_gear[:, 0], -1.0, 1.0)
        mujoco.mj_forward(model, d)

    def actuate(self, i: int, action: np.ndarray) -> np.ndarray:
        """The activation of every physics step of slot i's control period, (substeps, joints); see
        `actuate_rows`."""
        self.actuate_rows([i], np.asarray(action, dtype=float)[None])
        return self.period_activation[i].copy()

    def actuate_rows(self, rows: list[int], actions: np.ndarray) -> None:
        """Plan the control period of the slots `rows` (actions: one row each): the activation of each
        physics step into `period_activation`; advances their motor state to the period's end (`settle`
        corrects it when a period is cut short).

        The noise of eq. (1), each draw held for its interval (`MotorNoise.interval_s`), perturbs the
        torque command (instant motors) or the excitation before the filter (second-order). Each slot
        draws from its own generator, so planning the slots together gives each the draws and the motor
        state that planning it alone would.
        """
        K = self.substeps
        z = np.empty((len(rows), 2, K, C.N_JOINTS))
        for zi, i in zip(z, rows):
            self.noise.period_into(zi, i, self.rngs[i], K)
        z = z.transpose(1, 0, 2, 3)  # (2, rows, K, joints)
        U = self.task.noise.apply(actions[:, None, :], z)
        self.period_excitation[rows] = U
        if not self.second_order:
            self.period_activation[rows] = U
            self.excitation[rows] = self.activation[rows] = U[:, -1]
            return
        start = np.stack([self.excitation[rows], self.activation[rows]], axis=1)
        self.period_start[rows] = start
        out = self.filter.period @ np.concatenate([start, U], axis=1)  # every slot's period at once
        self.period_activation[rows] = out[:, :K]
        self.excitation[rows], self.activation[rows] = out[:, K], out[:, K + 1]

    def settle(self, i: int, physics_steps: int) -> None:
        """The motor state after only `physics_steps` of the period (a hit ended the episode there); the
        next movement starts with a fresh noise draw."""
        self.noise.restart(i)
        if not self.second_order:
            self.excitation[i] = self.activation[i] = self.period_excitation[i, physics_steps - 1]
        else:
            self.excitation[i], self.activation[i] = self.filter.state_after(
                physics_steps, *self.period_start[i], self.period_excitation[i])

    # ---- task -------------------------------------------------------------------------------
    def target(self, i: int) -> int:
        s = self.state[i]
        return int(s.sequence[s.pos]) if s.sequence is not None else 0

    def tolerance(self, i: int) -> float:
        """The curriculum's tolerance on this slot's keyboard: stage 1 relative to the key size (a sphere of
        the key's radius at the floor), stage 2 relative to the pitch (centre distances)."""
        return float(self.curriculum.tolerance * self._tolerance_scale[self.state[i].keyboard])

    def begin_phrase(self, i: int) -> bool:
        """Draw the next phrase (and, with several geometries, its keyboard) and reset the arm; False when
        the stimulus source is exhausted."""
        job = self.stimuli.sample(self.rngs[i], slot=i)
        s = self.state[i]
        if job is None or len(job.keys) == 0:
            s.finished, s.sequence = True, None
            return False
        s.seed = None if job.seed is None else tuple(np.atleast_1d(job.seed).tolist())
        if s.seed is not None:
            self.rngs[i] = _generator(s.seed)
        s.sequence, s.pos, s.steps, s.finished = np.asarray(job.keys), 0, 0, False
        s.releasing = False
        s.serial, self.phrases_begun = self.phrases_begun, self.phrases_begun + 1
        if len(self.keyboards) > 1:
            k = int(self.rngs[i].integers(len(self.keyboards)))
            if k != s.keyboard:
                s.keyboard = k
                self.datas[i] = mujoco.MjData(self.keyboards[k].model)
                self._views[i] = _Views.of(self.datas[i], self.index.fingertip_site)
        self.reset_arm(i)
        return True

    def observe(self, i: int) -> np.ndarray:
        return self.observe_all([i])[0]

    def observe_all(self, rows=None) -> np.ndarray:
        """Observations of the slots `rows` (default all), (len(rows), obs_size(task))."""
        rows = np.arange(self.n) if rows is None else np.asarray(rows, dtype=int)
        if self._sensed is None:
            views = [self._views[i] for i in rows]
            q = np.array([v.qpos for v in views])[:, self.index.joint_qpos]
            qd = np.array([v.qvel for v in views])[:, self.index.joint_dof]
            tip = np.array([v.fingertip for v in views])
        else:
            kp, kv = self.delay_steps
            felt = [self._sensed[i][-1 - min(kp, len(self._sensed[i]) - 1)] for i in rows]
            seen = [self._sensed[i][-1 - min(kv, len(self._sensed[i]) - 1)] for i in rows]
            q, qd = np.stack([f[0] for f in felt]), np.stack([f[1] for f in felt])
            tip = np.stack([s[2] for s in seen])
        kbs = np.array([self.state[i].keyboard for i in rows], dtype=int)
        targets = np.array([self.target(i) for i in rows], dtype=int)
        tgt = self._key_pos[kbs, targets]
        tol = (self.curriculum.tolerance * self._tolerance_scale[kbs])[:, None]  # as `tolerance`, every row
        parts = [q, qd * QVEL_SCALE, tol, tip, tgt, tgt - tip]
        if self.task.obs_layout == "v2":
            armed = np.array([[float(self.state[i].press.armed)] for i in rows])
            half = self._shown_half[kbs, targets] * HALF_EXTENT_SCALE
            parts += [self.activation[rows], self.excitation[rows], armed, half]
        if self.task.efference_steps:
            parts.append(self.commands[rows].reshape(len(rows), -1))
        return np.concatenate(parts, axis=1).astype(np.float32)

    def seed(self, seed: int) -> None:
        """Start over: same seed, same episodes (and the same phrase serial numbers)."""
        self.rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(self.n)]
        self.phrases_begun = 0

    def step(self, actions: np.ndarray, active: np.ndarray | None = None):
        """One control step for every (active) env. Returns reward, terminated, truncated, infos, hits.

        Episodes are single target characters; when one ends the next character of the phrase becomes
        the target without resetting the arm; at the end of a phrase the arm is reset with a new phrase.
        """
        n = self.n
        actions = np.asarray(actions, dtype=float).reshape(n, -1)
        reward = np.zeros(n)
        terminated = np.zeros(n, dtype=bool)
        truncated = np.zeros(n, dtype=bool)
        infos: list[dict] = [{} for _ in range(n)]
        hits: list[Hit] = []
        dt = self.model.opt.timestep
        rows = [i for i in range(n) if (active is None or active[i]) and not self.state[i].finished]
        if rows:
            self.actuate_rows(rows, actions[rows])
        if self.task.effort_weight:  # the effort term of every arm at once (reward_effort)
            effort = -self.task.effort_weight * np.square(np.clip(actions, -1.0, 1.0)).sum(axis=1)
        for i in rows:
            s = self.state[i]
            hit, unstable = self._physics(i, dt)
            if self._sensed is not None:
                self.sense(i)
            if self.task.efference_steps:
                self.commands[i, :-1] = self.commands[i, 1:]
                self.commands[i, -1] = np.clip(actions[i], -1.0, 1.0)
            s.steps += 1
            if unstable:
                # Unstable physics must never poison the replay buffer: restart the phrase.
                infos[i]["unstable"] = True
                truncated[i] = True
                self.begin_phrase(i)
                continue
            if hit is not None:
                hits.append(hit)
                infos[i]["hit"] = hit
            timed_out = s.steps >= self.max_steps
            if s.releasing:
                out = self.task_rules.release_outcome(s.armed, s.pressed_correct, timed_out)
            else:
                out = self.task_rules.outcome(self.fingertip(i), self.keyboard_of(i).reach_pos[self.target(i)],
                                              self.tolerance(i), hit, timed_out)
            reward[i] = out.reward
            infos[i].update(out.terms)
            if self.task.effort_weight:
                reward[i] += effort[i]
                infos[i]["reward_effort"] = float(effort[i])
            # a press before the phrase's last character: with episode_end release or phrase, not an episode's end
            within = hit is not None and self.task.stage == 2 and s.pos + 1 < len(s.sequence)
            if within and self.task.episode_end == "release":
                self._pressed(i, hit, infos[i])
            elif out.done or timed_out:
                goes_on = within and self.task.episode_end == "phrase"  # the next character, same episode
                terminated[i] = not goes_on and (out.done or out.terminal_timeout)
                truncated[i] = not goes_on and not terminated[i]
                self._end_episode(i, out, hit, infos[i])
        return reward, terminated, truncated, infos, hits

    def _pressed(self, i: int, hit: Hit, info: dict) -> None:
        """episode_end release: the press is paid and the next character becomes the target; the episode
        goes on until the release."""
        s = self.state[i]
        info["phrase_serial"], info["char_pos"] = s.serial, s.pos
        s.releasing, s.pressed_correct = True, hit.correct
        self._next_character(i)

    def _next_character(self, i: int) -> None:
        """The next character becomes the target. A seeded job redraws its generator from (seed, position):
        the same character of the same job then meets the same motor and policy noise on any keyboard,
        however long the characters before it took (common random numbers per keystroke, `vkbd compare`)."""
        s = self.state[i]
        s.pos += 1
        if s.seed is not None and s.pos < len(s.sequence):
            self.rngs[i] = _generator((*s.seed, s.pos))

    def _physics(self, i: int, dt: float) -> tuple[Hit | None, bool]:
        """Step slot i through its planned control period; stage 2 stops at the first hit. (hit, unstable)."""
        s, d = self.state[i], self.datas[i]
        kb = self.keyboards[s.keyboard]
        model, keypad = kb.model, kb.keypad
        views = self._views[i]
        ctrl, sensor = views.ctrl, views.sensordata
        k = self.index.fingertip_height  # the fingertip's height after each mj_step, in `sensor`
        step = mujoco.mj_step
        t0 = s.steps * self.substeps
        hit: Hit | None = None
        sub = 0
        fingertip = keypad.fingertip
        lo, hi = keypad.idle_band(s.press) if fingertip else (0.0, 0.0)
        for sub, u in enumerate(self.period_activation[i]):  # planned by `actuate_rows`
            ctrl[:] = u
            step(model, d)
            # fast paths: nothing can register or re-arm in this physics step
            if fingertip:
                if lo < sensor[k] <= hi:
                    continue
            elif d.ncon == 0 and s.press.armed:  # the paper's rule: nothing touches, nothing to re-arm
                continue
            h = self.register_contacts(i, (t0 + sub + 1) * dt)
            if fingertip:
                lo, hi = keypad.idle_band(s.press)
            if s.releasing and s.press.armed:  # released: that ends the episode of the last press
                self.settle(i, sub + 1)
                break
            if h is not None and hit is None:
                hit = h
                if self.task.stage == 2:
                    self.settle(i, sub + 1)
                    break  # the first hit ends the episode
        self.physics_steps += sub + 1
        return hit, not all(map(math.isfinite, views.qacc.tolist()))

    def _end_episode(self, i: int, out: Outcome, hit: Hit | None, info: dict) -> None:
        s = self.state[i]
        self.curriculum.record(out.success)
        info["episode_success"] = out.success
        info["episode_steps"] = s.steps
        if self.terminal_observations:
            info["terminal_observation"] = self.observe(i)  # before the target moves on
        info["episode_s"] = hit.t_s if hit is not None else s.steps * self.task.control_dt_s
        s.steps = 0
        if s.releasing:  # released (or out of time): the target moved on at the press
            s.releasing = False
            return
        info["phrase_serial"], info["char_pos"] = s.serial, s.pos
        self._next_character(i)
        if s.pos >= len(s.sequence):
            info["phrase_done"] = True
            self.begin_phrase(i)
