"""Two-stage curriculum training with SB3's SAC, read top to bottom.

Stage 1 reaches for random keys, stage 2 types corpus text (Sect. 3.5); both on keyboards whose key size
and pitch are drawn per phrase, so the policy learns how size and distance trade against time. One
`Run` trains the stages in order in one process: the networks carry over, each stage gets a new replay
buffer and its own curriculum.

Throughput: N arms step in one process (`TypingVecEnv`), and SAC takes `gradient_steps` updates per
vector step of N env steps (update-to-data ratio gradient_steps / N) instead of one per env step
(benchmarks/train_throughput.py); each stage may take its own count.

SB3 is extended only through public points: a callback, and a torch forward hook on its target critic
(`model.critic_target`) that bounds the bootstrapped values. The one private attribute a resume needs
(the update count) is read and written in vkbd.train.sb3_compat only.

The run's other jobs each have their module: its options (vkbd.train.config), what it carries from one
process to the next (state), its logs and progress bar (runlog), checkpoints (checkpoint) and the policy
it ships (export).
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import torch
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback

from vkbd.env.core import TaskConfig, TypingBatch
from vkbd.env.curriculum import Curriculum
from vkbd.env.typing_env import make_batch, make_curriculum, make_pointing_batch
from vkbd.errors import VkbdError
from vkbd.layout import load_layout
from vkbd.layout.schema import Layout
from vkbd.model.reach import check_reach
from vkbd.paths import default_layout_path
from vkbd.train.checkpoint import checkpoint_dir, load_checkpoint, read_state, save_checkpoint
from vkbd.train.config import TrainConfig
from vkbd.train.export import export_policy
from vkbd.train.runlog import RunLog, StageProgress
from vkbd.train.state import RunState, Snapshot, StageResult
from vkbd.train.vec_env import TypingVecEnv


# ---- the guards: the target critic bounded by the largest return, the critic warm-up -------------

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


class CriticWarmup:
    """Every stage after stage 1 starts from networks fitted to the previous stage's reward (earlier in this
    run, or in the run `--init-from` names), so for its first `steps` env steps only the critics learn: they
    first fit the new reward for the policy they have, before the actor follows their gradient (an actor
    chasing critics fitted to the old reward degraded)."""

    def __init__(self, actor: torch.nn.Module, steps: int):
        self.actor = actor
        self.steps = steps
        self.frozen = False

    def update(self, stage: int, step: int) -> bool:
        """Freeze or free the actor for `step` of `stage`; True when the warm-up has just ended."""
        frozen = stage != 1 and step < self.steps
        if frozen == self.frozen:
            return False
        for p in self.actor.parameters():
            p.requires_grad_(not frozen)
        self.frozen = frozen
        return not frozen


# ---- a stage's arms, and the learner ----------------------------------------------------------

def stage_batch(cfg: TrainConfig, layout: Layout, stage: int, saved_curriculum: dict | None) -> TypingBatch:
    """The stage's N arms with its curriculum (continued from `saved_curriculum`), seeded by run and stage."""
    task = cfg.task(stage)
    lab = None
    if cfg.lab:
        from vkbd.env.pointing import lab_curriculum, lab_keyboards

        lab = lab_keyboards(layout)
    base = lab_curriculum(lab[0], stage) if lab else make_curriculum(layout, stage)
    curriculum = Curriculum(base.config.model_copy(update={"interval_steps": cfg.curriculum_interval_steps}))
    if saved_curriculum:
        curriculum.load_state_dict(saved_curriculum)
    seed = stage_seed(cfg, stage)
    if lab:
        return make_pointing_batch(layout, cfg.condition, cfg.n_envs, task, curriculum, seed=seed, arm=cfg.arm)
    return make_batch(layout, cfg.condition, cfg.n_envs, task, cfg.corpus, curriculum, seed=seed, arm=cfg.arm)


def value_bound(task: TaskConfig, gamma: float) -> float:
    """The largest return from any state: one episode's largest reward, or, when an episode runs through a
    phrase's presses (`episode_end` phrase), that reward earned at every step, reward / (1 - gamma)."""
    best = task.make_task().max_return
    return best / (1.0 - gamma) if task.stage == 2 and task.episode_end == "phrase" else best


def stage_seed(cfg: TrainConfig, stage: int) -> int:
    return cfg.seed * 1000 + stage


def make_learner(cfg: TrainConfig, env: TypingVecEnv, seed: int) -> SAC:
    """SB3's SAC, or sb3-contrib's CrossQ (a SAC without target networks whose critics see the batch's
    states and next states in one batch-renormalised pass): the same actor, buffer and entropy tuning.
    CrossQ runs with the cheaper update of vkbd.train.fast_crossq (the same arithmetic)."""
    net_arch = list(cfg.hidden) if cfg.critic_hidden is None else \
        dict(pi=list(cfg.hidden), qf=list(cfg.critic_hidden))
    common = dict(learning_rate=cfg.learning_rate, buffer_size=cfg.buffer_size,
                  learning_starts=cfg.learning_starts, batch_size=cfg.batch_size, gamma=cfg.gamma, train_freq=1,
                  gradient_steps=cfg.gradient_steps[min(cfg.stages)], ent_coef=f"auto_{cfg.ent_coef_init}",
                  policy_kwargs=dict(net_arch=net_arch), seed=seed, device="cpu", verbose=0)
    if cfg.algorithm == "crossq":
        from sb3_contrib import CrossQ

        from vkbd.train.fast_crossq import fused_adam_kwargs, use_fast_batch_renorm, use_quick_modes

        common["policy_kwargs"]["optimizer_kwargs"] = fused_adam_kwargs()
        model = CrossQ("MlpPolicy", env, **common)
        use_fast_batch_renorm(model.policy)
        use_quick_modes(model.policy)
        return model
    return SAC("MlpPolicy", env, tau=cfg.tau, **common)


# ---- within a stage: curriculum, warm-up, log, progress, checkpoints --------------------------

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
        if run.warmup.update(run.stage, step):
            run.log_event("critic warm-up over: the actor learns again")
        if cur.update(step):
            run.log_event(f"tolerance -> {cur.tolerance * 1000:.1f} mm")
        if step - self.last_log >= run.cfg.log_every_steps:
            self.last_log = step
            run.log_row()
            run.maybe_snapshot()
            if run.cfg.stop_at_perfect_snapshot and run.perfect_snapshot():
                run.log_event("stopped: the kept snapshot scored 100 % at the floor, nothing later can rank above it")
                run.stopped_perfect = True
                return False
        run.progress.update(step, run.rate(), cur)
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


# ---- the run: its stages in order, then the policy to ship -----------------------------------

class Run:
    """One `vkbd train` invocation for one condition."""

    def __init__(self, cfg: TrainConfig, resume: bool, progress=None, parent_command: list[str] | None = None):
        self.cfg = cfg
        self.out = Path(cfg.out)
        self.parent_command = parent_command
        self.layout = load_layout(cfg.layout or default_layout_path(), checks=[check_reach])
        self.log = RunLog(self.out)
        self.progress = StageProgress(progress)
        self.t0 = time.monotonic()
        torch.set_num_threads(cfg.torch_threads)
        self.resume = resume
        self.state = RunState.resumed(read_state(self.out), cfg) if resume else RunState.fresh(cfg)
        self.wall0 = self.state.wall_s  # the wall time of the processes before this one
        self.stage = self.state.stage(cfg)
        self.model: SAC | None = None
        self.critic_bound: CriticBound | None = None
        self.warmup: CriticWarmup | None = None
        self.batch: TypingBatch | None = None
        self.converged = False
        self.stopped_perfect = False  # the last stage ended at a snapshot nothing later could beat
        self._test_phrases: list[str] | None = None

    def execute(self) -> Path:
        """Train the remaining stages; returns the directory of the policy to ship."""
        cfg = self.cfg
        self.out.mkdir(parents=True, exist_ok=True)
        (self.out / "config.json").write_text(json.dumps(cfg.model_dump(mode="json"), indent=2))
        while self.state.stage_index < len(cfg.stages):
            self.run_stage(cfg.stages[self.state.stage_index])
        final = self.export(self.out / "policy")
        best, last = self.state.best, self.state.stage_done[str(cfg.stages[-1])]
        best_dir = self.out / "best-policy"
        if not (best_dir.is_dir() and best is not None):
            return final
        if self.stopped_perfect:  # the final policy cannot rank above the snapshot: ship the snapshot
            return best_dir
        final_accuracy = None
        if best.typing_accuracy is not None:
            final_accuracy = self.typing_test(final)
            self.log_event(f"final policy: typing accuracy {final_accuracy:.1%} "
                           f"(best snapshot {best.typing_accuracy:.1%} at step {best.steps})")
        return best_dir if best.beats(last, final_accuracy) else final

    def run_stage(self, stage: int) -> None:
        """Train one stage's remaining steps, then record what it reached and checkpoint."""
        cfg, state = self.cfg, self.state
        self.stage = stage
        first_build = self.model is None
        self.build_model(stage)
        if first_build and self.resume:
            load_checkpoint(checkpoint_dir(self.out), self.model)
        elif first_build and cfg.init_from:
            self.start_from(Path(cfg.init_from))
        if not self.resume:  # a fresh stage starts counting here; a resumed one kept its start
            state.stage_start = int(self.model.num_timesteps)
            state.stage_wall_start = self.wall_s()
        self.stage_t0 = time.monotonic()
        self._stage_t0_steps = self.stage_steps()
        remaining = cfg.steps[stage] - self.stage_steps()
        self.progress.start(f"{cfg.condition} stage {stage}", total=cfg.steps[stage], completed=self.stage_steps())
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
        state.stage_done[str(stage)] = StageResult(
            steps=self.stage_steps(), tolerance_m=cur.tolerance, success_rate=cur.success_rate,
            converged=self.converged, wall_s=round(self.wall_s() - state.stage_wall_start, 1))
        self.log_row()
        state.stage_index += 1
        state.stage_start = int(self.model.num_timesteps)
        state.curriculum[str(stage)] = cur.state_dict()
        self.checkpoint()
        self.resume = False
        self.converged = False

    def build_model(self, stage: int) -> None:
        """The stage's arms; SAC on them (first stage), or the same SAC moved onto them (later stages)."""
        self.batch = stage_batch(self.cfg, self.layout, stage, self.state.curriculum.get(str(stage)))
        env = TypingVecEnv(self.batch)
        if self.model is None:
            self.model = make_learner(self.cfg, env, stage_seed(self.cfg, stage))
            # CrossQ bootstraps from its live critics, in the same pass that fits them: no target to bound
            self.critic_bound = CriticBound(self.model.critic_target) if self.cfg.algorithm == "sac" else None
            self.warmup = CriticWarmup(self.model.actor, self.cfg.critic_warmup_steps)
        else:
            # New stage: new reward, so a new replay buffer; networks and optimisers carry over. set_env
            # (force_reset) makes the next learn() start from a reset of the new env.
            self.model.set_env(env, force_reset=True)
            self.model.replay_buffer.reset()
        self.model.gradient_steps = self.cfg.gradient_steps[stage]
        if self.critic_bound is not None:
            self.critic_bound.q_max = value_bound(self.cfg.task(stage), self.cfg.gamma)

    def start_from(self, run_dir: Path) -> None:
        """--stage 2 --init-from RUN: the networks of a run that trained stage 1, and its step count (so
        SAC acts with the policy from the first step rather than at random)."""
        saved = load_checkpoint(checkpoint_dir(run_dir), self.model, with_buffer=False)
        done = saved.get("stage_done", {}).get("1")
        if done is None:
            raise VkbdError(f"--init-from {run_dir}: that run has not finished stage 1")
        self.model.num_timesteps = int(saved["num_timesteps"])
        self.state.init_from = str(run_dir)
        self.state.stage_done["1"] = StageResult.model_validate(dict(done, run=str(run_dir)))
        self.wall0 = float(saved.get("wall_s", 0.0))

    def checkpoint(self) -> None:
        self.state.wall_s = self.wall_s()
        self.state.curriculum[str(self.stage)] = self.batch.curriculum.state_dict()
        save_checkpoint(self.out, self.model, self.state.to_json())

    def maybe_snapshot(self) -> None:
        """Keep the best policy of the last stage so far (by `rank`, over the last `snapshot_window`
        episodes), so a late collapse of SAC cannot take the result with it."""
        if self.stage != self.cfg.stages[-1]:
            return
        cur = self.batch.curriculum
        if len(cur.outcomes) < min(self.cfg.snapshot_window, cur.config.window):
            return
        candidate = Snapshot.take(self.stage_steps(), cur.tolerance, cur.success_rate, self.wall_s())
        if self.cfg.snapshot_eval_phrases and cur.at_floor:
            self.tested_snapshot(candidate)
        elif self.state.best is None or candidate.beats(self.state.best):
            self.state.best = candidate
            self.export(self.out / "best-policy", snapshot=candidate)
            self.log_event(f"best policy so far: tolerance {cur.tolerance * 1000:.1f} mm, success {cur.success_rate:.1%}")

    def tested_snapshot(self, candidate: Snapshot) -> None:
        """At the floor, with `snapshot_eval_phrases`: a policy the window proposes (a new best success)
        or one `snapshot_eval_every_steps` after the last test takes the typing test, and the best by the
        test is kept."""
        state, step = self.state, candidate.steps
        proposed = state.window_best is None or candidate.beats(state.window_best)
        due = state.last_test_step is None or step - state.last_test_step >= self.cfg.snapshot_eval_every_steps
        if not (proposed or due):
            return
        if proposed:
            state.window_best = candidate
        state.last_test_step = step
        trial = self.export(self.out / "candidate-policy", snapshot=candidate)
        candidate.typing_accuracy = self.typing_test(trial)
        kept = state.best is None or candidate.beats(state.best)
        if kept:
            state.best = candidate
            self.export(self.out / "best-policy", snapshot=candidate)
        shutil.rmtree(trial, ignore_errors=True)
        self.log_event(f"typing test: accuracy {candidate.typing_accuracy:.1%} (window success "
                       f"{candidate.success_rate:.1%}){'; best policy so far' if kept else ''}")

    def perfect_snapshot(self) -> bool:
        """The last stage's kept snapshot lies at the curriculum's floor with a perfect score (its typing
        test, else the window's success): by `Snapshot.beats` no later policy can rank above it."""
        best, cur = self.state.best, self.batch.curriculum
        if self.stage != self.cfg.stages[-1] or best is None or not cur.at_floor \
                or round(best.tolerance_m, 6) != round(cur.tolerance, 6):
            return False
        score = best.typing_accuracy if best.typing_accuracy is not None else best.success_rate
        return round(score, 4) >= 1.0

    def typing_test(self, policy_dir: Path) -> float:
        from vkbd.train.evaluation import evaluation_phrases, typing_accuracy

        if self._test_phrases is None:  # the same phrases for every test of the run: read them once
            self._test_phrases = evaluation_phrases(self.layout, self.cfg.snapshot_eval_phrases)
        return typing_accuracy(policy_dir, self.layout, self._test_phrases)

    def export(self, directory: Path, snapshot: Snapshot | None = None) -> Path:
        return export_policy(directory, self.cfg, self.layout, self.model, self.state, self.wall_s(), snapshot,
                             self.parent_command)

    # -- counters and clocks
    def stage_steps(self) -> int:
        return int(self.model.num_timesteps) - int(self.state.stage_start)

    def rate(self) -> float:
        """Env steps per second in this process (not counting steps before a resume)."""
        return (self.stage_steps() - self._stage_t0_steps) / max(1e-9, time.monotonic() - self.stage_t0)

    def wall_s(self) -> float:
        return self.wall0 + time.monotonic() - self.t0

    # -- the logs
    def log_event(self, text: str) -> None:
        self.log.event(self.wall_s(), self.model.num_timesteps, self.stage, text)

    def log_row(self) -> None:
        self.log.row(wall_s=self.wall_s(), step=self.model.num_timesteps, stage=self.stage,
                     stage_step=self.stage_steps(), curriculum=self.batch.curriculum, steps_per_s=self.rate(),
                     sb3_values=self.model.logger.name_to_value)


def train(cfg: TrainConfig, resume: bool = False, progress=None,
          parent_command: list[str] | None = None) -> tuple[RunState, Path]:
    """Train; returns (the run's state, the directory of the policy to ship)."""
    run = Run(cfg, resume, progress, parent_command)
    chosen = run.execute()
    return run.state, chosen
