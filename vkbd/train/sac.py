"""Two-stage curriculum training with SB3's SAC, read top to bottom.

Stage 1 reaches for random keys, stage 2 types corpus text (Sect. 3.5); both on keyboards whose key size
and pitch are drawn per phrase, so the policy learns how size and distance trade against time. One
`Run` trains the stages in order in one process: the networks carry over, each stage gets a new replay
buffer and its own curriculum.

Throughput: N arms step in one process (`TypingVecEnv`), and SAC takes `gradient_steps` updates per
vector step of N env steps (update-to-data ratio gradient_steps / N) instead of one per env step
(benchmarks/train_throughput.py).

SB3 is extended only through public points: a callback, and a torch forward hook on its target critic
(`model.critic_target`) that bounds the bootstrapped values. The one private attribute a resume needs
(the update count) is read and written in vkbd.train.sb3_compat only.
"""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path
from typing import Literal

import torch
from pydantic import BaseModel, ConfigDict, Field
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback

from vkbd.env.core import ObsLayout, TaskConfig
from vkbd.env.curriculum import Curriculum
from vkbd.env.noise import MotorNoise
from vkbd.env.typing_env import make_batch, make_curriculum, make_pointing_batch
from vkbd.errors import VkbdError
from vkbd.layout import load_layout
from vkbd.model.arm import ArmConfig
from vkbd.model.reach import check_reach
from vkbd.paths import default_layout_path
from vkbd.policy.actor import actor_state_from_sb3
from vkbd.policy.io import save_policy
from vkbd.train.checkpoint import checkpoint_dir, load_checkpoint, read_state, save_checkpoint
from vkbd.train.metadata import policy_metadata
from vkbd.train.vec_env import TypingVecEnv


# Key pitch and key size each 0.6-1.4 x the layout's, keys never larger than the pitch allows: 15 keyboards.
SCALES = (0.6, 0.8, 1.0, 1.2, 1.4)
TRAINING_KEYBOARDS = tuple((pitch, size) for pitch in SCALES for size in SCALES if size <= pitch)


class TrainConfig(BaseModel):
    """One training run: every hyper-parameter, the arm, the noise, the seed (recorded in the policy)."""

    model_config = ConfigDict(extra="forbid")
    condition: Literal["mid-air", "surface"] = "mid-air"
    lab: bool = False  # train on the pointing lab (vkbd.env.pointing) on the layout's plane instead of typing
    stages: list[Literal[1, 2]] = [1, 2]
    steps: dict[int, int] = {1: 400_000, 2: 1_200_000}  # env steps per stage (stage 1 stops at convergence)
    layout: str = str(default_layout_path())
    corpus: str | None = None  # stage-2 text; None: the built-in corpus
    out: str = "runs/mid-air"
    seed: int = 0
    arm: ArmConfig = ArmConfig()
    noise: MotorNoise | None = None  # None: the actuator's own (MotorNoise.for_actuator)
    reward_step: float = -0.1
    # share of phrases that start anywhere in the joint ranges, motors anywhere in theirs (docs/training.md)
    reset_spread: float = Field(0.0, ge=0, le=1)
    obs_layout: ObsLayout = "v2"
    # keyboard geometry per phrase: (pitch, key size) scales of the layout (docs/training.md)
    keyboard_scales: tuple[tuple[float, float], ...] = TRAINING_KEYBOARDS
    curriculum_interval_steps: int = Field(5_000, gt=0)  # at most one tolerance step per this many env steps
    n_envs: int = Field(16, gt=0)
    gradient_steps: int = Field(2, gt=0)  # per vector step of n_envs env steps
    batch_size: int = Field(256, gt=0)
    learning_rate: float = Field(3e-4, gt=0)
    gamma: float = Field(0.99, gt=0, lt=1)
    tau: float = Field(0.005, gt=0, le=1)
    buffer_size: int = Field(300_000, gt=0)
    learning_starts: int = Field(5_000, ge=0)
    # SB3's default initial entropy coefficient of 1.0 pays so much entropy per step that the agent avoids
    # ending episodes; auto-tuned from here.
    ent_coef_init: float = Field(0.1, gt=0)
    hidden: tuple[int, int] = (256, 256)  # 128 x 128: as good in stage 1, 1.8x cheaper updates; stage 2 unproven (docs/decisions.md)
    checkpoint_every_s: float = Field(300.0, gt=0)
    log_every_steps: int = Field(5_000, gt=0)
    torch_threads: int = Field(1, gt=0)
    stop_stage1_at_floor: bool = True  # stage 1 "until convergence": stop once at the key radius and > 90 %
    init_from: str | None = None  # --stage 2 only: the checkpoint of a run that trained stage 1
    critic_warmup_steps: int = Field(20_000, ge=0)  # stage 2: actor frozen this many env steps
    snapshot_window: int = Field(200, gt=0)  # episodes behind a best-policy snapshot's success rate

    def noise_model(self) -> MotorNoise:
        return self.noise or MotorNoise.for_actuator(self.arm.motor.actuator, control_dt_s=0.02)

    def task(self, stage: int) -> TaskConfig:
        return TaskConfig(stage=stage, noise=self.noise_model(), reward_step=self.reward_step,
                          obs_layout=self.obs_layout, keyboard_scales=self.keyboard_scales,
                          reset_spread=self.reset_spread, count_misses=self.lab)


# ---- the target critic bounded by the largest return ----------------------------------------------

class CriticBound:
    """Clamps the target critic's values to `q_max` (a forward hook on `model.critic_target`).

    No return can exceed the largest reward an episode can earn, yet without the bound the target critic
    drifted above it in stage 2, and each drift ended in a collapse of the policy (docs/decisions.md).
    """

    def __init__(self, critic: torch.nn.Module):
        self.q_max: float | None = None
        critic.register_forward_hook(self._clamp)

    def _clamp(self, module, inputs, qs):
        return qs if self.q_max is None else tuple(q.clamp(max=self.q_max) for q in qs)


# ---- progress, log, curriculum ----------------------------------------------------------------

class StageCallback(BaseCallback):
    """Drives the curriculum, the critic warm-up, the log, the progress bar and periodic checkpoints."""

    def __init__(self, run: "Run"):
        super().__init__()
        self.run = run
        self.last_log = run.stage_steps()
        self.last_ckpt = time.monotonic()

    def _on_step(self) -> bool:
        run = self.run
        cur = run.batch.curriculum
        step = run.stage_steps()
        run.set_actor_frozen(run.critic_warmup_due(step))
        if cur.update(step):
            run.log_event(f"tolerance -> {cur.tolerance * 1000:.1f} mm")
        if step - self.last_log >= run.cfg.log_every_steps:
            self.last_log = step
            run.log_row()
            run.maybe_snapshot()
        run.progress_update()
        if time.monotonic() - self.last_ckpt >= run.cfg.checkpoint_every_s:
            self.last_ckpt = time.monotonic()
            run.checkpoint()
        if run.stage == 1 and run.cfg.stop_stage1_at_floor and stage1_converged(cur):
            run.log_event("stage 1 converged: tolerance at the key radius with > 90 % success")
            run.converged = True
            return False
        return step < run.cfg.steps[run.stage]


def stage1_converged(cur: Curriculum) -> bool:
    """Stage 1 runs 'until convergence' (Sect. 3.5): at the floor, with the success threshold met."""
    return cur.at_floor and len(cur.outcomes) >= cur.config.min_episodes and \
        cur.success_rate > cur.config.success_threshold


def better_snapshot(best: dict | None, final: dict) -> bool:
    """Is the best snapshot better than the final weights? Smaller tolerance first, then success."""
    if best is None:
        return False
    return (-round(best["tolerance_m"], 6), best["success_rate"]) > \
        (-round(final["tolerance_m"], 6), final["success_rate"])


class Run:
    """State of one `vkbd train` invocation for one condition."""

    def __init__(self, cfg: TrainConfig, resume: bool, progress=None, parent_command: list[str] | None = None):
        self.cfg = cfg
        self.out = Path(cfg.out)
        self.progress = progress
        self.parent_command = parent_command
        self.task_id = None
        self.layout = load_layout(cfg.layout, checks=[check_reach])
        self.state: dict = {"stage_index": 0, "stage_start": 0, "stage_done": {}, "wall_s": 0.0,
                            "curriculum": {}, "config": cfg.model_dump(mode="json")}
        self.converged = False
        self.t0 = time.monotonic()
        self.wall0 = 0.0
        self._frozen = False
        torch.set_num_threads(cfg.torch_threads)
        self.resume = resume
        if resume:
            self.state.update(read_state(self.out))
            self.state["config"] = cfg.model_dump(mode="json")
            self.wall0 = self.state["wall_s"]
            self._reopen_last_stage()
        self.stage = cfg.stages[self.state["stage_index"]] if self.state["stage_index"] < len(cfg.stages) else None
        self.model: SAC | None = None
        self.critic_bound: CriticBound | None = None
        self.batch = None

    def _reopen_last_stage(self) -> None:
        """`--resume --steps N` on a finished run: continue its last stage up to N steps."""
        st, cfg = self.state, self.cfg
        if st["stage_index"] < len(cfg.stages):
            return
        last = str(cfg.stages[-1])
        done = st["stage_done"].get(last)
        if done and cfg.steps[int(last)] > done["steps"]:
            st["stage_index"] = len(cfg.stages) - 1
            st["stage_start"] = st["num_timesteps"] - done["steps"]
            del st["stage_done"][last]

    # -- helpers
    def stage_steps(self) -> int:
        return int(self.model.num_timesteps) - int(self.state["stage_start"])

    def rate(self) -> float:
        """Env steps per second in this process (not counting steps before a resume)."""
        return (self.stage_steps() - self._stage_t0_steps) / max(1e-9, time.monotonic() - self.stage_t0)

    def wall_s(self) -> float:
        return self.wall0 + time.monotonic() - self.t0

    def critic_warmup_due(self, step: int) -> bool:
        """Every stage after stage 1 starts from networks fitted to the previous stage's reward (earlier in
        this run, or in the run `--init-from` names), so its first `critic_warmup_steps` warm the critics up."""
        return self.stage != 1 and step < self.cfg.critic_warmup_steps

    def set_actor_frozen(self, frozen: bool) -> None:
        """Critic warm-up: the critics first learn the new stage's reward for the policy they have, before
        the actor follows their gradient (an actor chasing critics fitted to the old reward degraded)."""
        if frozen == self._frozen:
            return
        for p in self.model.actor.parameters():
            p.requires_grad_(not frozen)
        self._frozen = frozen
        if not frozen:
            self.log_event("critic warm-up over: the actor learns again")

    def log_event(self, text: str) -> None:
        with open(self.out / "events.log", "a") as fh:
            fh.write(f"{self.wall_s():8.0f}s step {self.model.num_timesteps:>9} stage {self.stage}: {text}\n")

    def log_row(self) -> None:
        cur = self.batch.curriculum
        path = self.out / "log.csv"
        new = not path.exists()
        vals = self.model.logger.name_to_value
        row = {"wall_s": round(self.wall_s(), 1), "step": int(self.model.num_timesteps), "stage": self.stage,
               "stage_step": self.stage_steps(), "tolerance_m": round(cur.tolerance, 5),
               "success_rate": round(cur.success_rate, 4),
               "steps_per_s": round(self.rate(), 1),
               "ent_coef": vals.get("train/ent_coef", float("nan")),
               "critic_loss": vals.get("train/critic_loss", float("nan")),
               "actor_loss": vals.get("train/actor_loss", float("nan"))}
        with open(path, "a", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(row))
            if new:
                w.writeheader()
            w.writerow(row)

    def progress_update(self) -> None:
        if self.progress is None:
            return
        cur = self.batch.curriculum
        self.progress.update(self.task_id, completed=self.stage_steps(),
                             info=f"{self.rate():5.0f} steps/s  tol {cur.tolerance * 1000:6.1f} mm  "
                                  f"success {cur.success_rate:5.1%}")

    def maybe_snapshot(self) -> None:
        """Keep the best policy of the last stage so far (smallest tolerance, then highest success over the
        last `snapshot_window` episodes), so a late collapse of SAC cannot take the result with it."""
        if self.stage != self.cfg.stages[-1]:
            return
        cur = self.batch.curriculum
        if len(cur.outcomes) < min(self.cfg.snapshot_window, cur.config.window):
            return
        score = (-round(cur.tolerance, 6), round(cur.success_rate, 4))
        best = self.state.get("best")
        if best is None or score > tuple(best["score"]):
            self.state["best"] = {"score": list(score), "steps": self.stage_steps(), "tolerance_m": cur.tolerance,
                                  "success_rate": cur.success_rate, "wall_s": round(self.wall_s(), 1)}
            self.export(self.out / "best-policy", snapshot=self.state["best"])
            self.log_event(f"best policy so far: tolerance {cur.tolerance * 1000:.1f} mm, success {cur.success_rate:.1%}")

    def checkpoint(self) -> None:
        self.state["wall_s"] = self.wall_s()
        self.state["curriculum"][str(self.stage)] = self.batch.curriculum.state_dict()
        self.state["stage_wall_start"] = self._stage_wall_start
        save_checkpoint(self.out, self.model, self.state)

    # -- the run
    def build_model(self, stage: int) -> None:
        cfg = self.cfg
        task = cfg.task(stage)
        lab = None
        if cfg.lab:
            from vkbd.env.pointing import lab_curriculum, lab_keyboards

            lab = lab_keyboards(self.layout)
        base = lab_curriculum(lab[0], stage) if lab else make_curriculum(self.layout, stage)
        curriculum = Curriculum(base.config.model_copy(update={"interval_steps": cfg.curriculum_interval_steps}))
        saved = self.state["curriculum"].get(str(stage))
        if saved:
            curriculum.load_state_dict(saved)
        seed = cfg.seed * 1000 + stage
        if lab:
            self.batch = make_pointing_batch(self.layout, cfg.condition, cfg.n_envs, task, curriculum, seed=seed,
                                             arm=cfg.arm)
        else:
            self.batch = make_batch(self.layout, cfg.condition, cfg.n_envs, task, cfg.corpus, curriculum,
                                    seed=seed, arm=cfg.arm)
        env = TypingVecEnv(self.batch)
        if self.model is None:
            self.model = SAC("MlpPolicy", env, learning_rate=cfg.learning_rate, buffer_size=cfg.buffer_size,
                             learning_starts=cfg.learning_starts, batch_size=cfg.batch_size, tau=cfg.tau,
                             gamma=cfg.gamma, train_freq=1, gradient_steps=cfg.gradient_steps,
                             ent_coef=f"auto_{cfg.ent_coef_init}", policy_kwargs=dict(net_arch=list(cfg.hidden)),
                             seed=seed, device="cpu", verbose=0)
            self.critic_bound = CriticBound(self.model.critic_target)
        else:
            # New stage: new reward, so a new replay buffer; networks and optimisers carry over. set_env
            # (force_reset) makes the next learn() start from a reset of the new env.
            self.model.set_env(env, force_reset=True)
            self.model.replay_buffer.reset()
        self.critic_bound.q_max = task.make_task().max_return

    def execute(self) -> Path:
        """Train the remaining stages; returns the directory of the policy to ship."""
        cfg = self.cfg
        self.out.mkdir(parents=True, exist_ok=True)
        (self.out / "config.json").write_text(json.dumps(cfg.model_dump(mode="json"), indent=2))
        while self.state["stage_index"] < len(cfg.stages):
            self.stage = cfg.stages[self.state["stage_index"]]
            first_build = self.model is None
            self.build_model(self.stage)
            if first_build and self.resume:
                load_checkpoint(checkpoint_dir(self.out), self.model)
            elif first_build and cfg.init_from:
                self.start_from(Path(cfg.init_from))
            if not self.resume:  # a fresh stage starts counting here; a resumed one kept its start
                self.state["stage_start"] = int(self.model.num_timesteps)
                self._stage_wall_start = self.wall_s()
            else:
                self._stage_wall_start = self.state.get("stage_wall_start", 0.0)
            self.stage_t0 = time.monotonic()
            self._stage_t0_steps = self.stage_steps()
            remaining = cfg.steps[self.stage] - self.stage_steps()
            if self.progress is not None:
                if self.task_id is not None:
                    self.progress.remove_task(self.task_id)
                self.task_id = self.progress.add_task(f"{cfg.condition} stage {self.stage}", total=cfg.steps[self.stage],
                                                      completed=self.stage_steps(), info="")
            self.log_event(f"start ({remaining} steps to go)")
            try:
                if remaining > 0:
                    self.model.learn(total_timesteps=remaining, callback=StageCallback(self),
                                     reset_num_timesteps=False, log_interval=None)
            except KeyboardInterrupt:
                self.checkpoint()
                self.log_event("interrupted: checkpoint saved")
                raise
            cur = self.batch.curriculum
            self.state["stage_done"][str(self.stage)] = {
                "steps": self.stage_steps(), "tolerance_m": cur.tolerance, "success_rate": cur.success_rate,
                "converged": self.converged, "wall_s": round(self.wall_s() - self._stage_wall_start, 1)}
            self.log_row()
            self.state["stage_index"] += 1
            self.state["stage_start"] = int(self.model.num_timesteps)
            self.state["curriculum"][str(self.stage)] = cur.state_dict()
            self.checkpoint()
            self.resume = False
            self.converged = False
        final = self.export()
        last = self.state["stage_done"][str(cfg.stages[-1])]
        best = self.out / "best-policy"
        return best if best.is_dir() and better_snapshot(self.state.get("best"), last) else final

    def start_from(self, run_dir: Path) -> None:
        """--stage 2 --init-from RUN: the networks of a run that trained stage 1, and its step count (so
        SAC acts with the policy from the first step rather than at random)."""
        init_state = load_checkpoint(checkpoint_dir(run_dir), self.model, with_buffer=False)
        if "1" not in init_state.get("stage_done", {}):
            raise VkbdError(f"--init-from {run_dir}: that run has not finished stage 1")
        self.model.num_timesteps = int(init_state["num_timesteps"])
        self.state["init_from"] = str(run_dir)
        self.state["stage_done"]["1"] = dict(init_state["stage_done"]["1"], run=str(run_dir))
        self.wall0 = float(init_state.get("wall_s", 0.0))

    def export(self, directory: Path | None = None, snapshot: dict | None = None) -> Path:
        """Actor-only policy + metadata into DIR/policy (what `policies/<condition>/` ships)."""
        cfg = self.cfg
        stages = {k: dict(v) for k, v in self.state["stage_done"].items()}
        if snapshot is not None:  # a mid-stage snapshot: its own step, tolerance and success
            stages[str(self.stage)] = {"steps": snapshot["steps"], "tolerance_m": snapshot["tolerance_m"],
                                       "success_rate": snapshot["success_rate"], "snapshot": True,
                                       "wall_s": round(self.wall_s() - self._stage_wall_start, 1)}
        meta = policy_metadata(config=cfg.model_dump(mode="json"), condition=cfg.condition,
                               layout_name=f"pointing-lab on {self.layout.name}" if cfg.lab else self.layout.name, arm=cfg.arm, task=cfg.task(2), hidden=cfg.hidden,
                               stages=stages, wall_s=self.wall_s(), seed=cfg.seed,
                               ent_coef=float(self.model.log_ent_coef.detach().exp()), snapshot=snapshot,
                               parent_command=self.parent_command)
        return save_policy(directory or self.out / "policy", actor_state_from_sb3(self.model.actor), meta)


def train(cfg: TrainConfig, resume: bool = False, progress=None, parent_command: list[str] | None = None) -> tuple[dict, Path]:
    """Train; returns (the run's state, the directory of the policy to ship)."""
    run = Run(cfg, resume, progress, parent_command)
    chosen = run.execute()
    return run.state, chosen
