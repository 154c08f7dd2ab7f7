"""Two-stage curriculum training with SB3's SAC, read top to bottom.

Throughput: N arms step in one process (`TypingVecEnv`), and SAC takes `gradient_steps` updates per
vector step of N env steps (update-to-data ratio gradient_steps / N), instead of SB3's default of one
update per env step. See benchmarks/train_throughput.py.

Checkpoints (`DIR/checkpoint/`) hold everything to resume exactly: network, optimiser and
entropy-coefficient state (torch, loaded with weights_only=True), the replay buffer (npz, no pickle),
curriculum and counters (JSON). Nothing in them runs code when loaded.
"""

from __future__ import annotations

import csv
import json
import shutil
import time
from pathlib import Path
from typing import Literal

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback

from vkbd import __version__
from vkbd.env.core import TaskConfig
from vkbd.env.noise import MotorNoise
from vkbd.env.typing_env import TypingVecEnv, make_batch, make_curriculum
from vkbd.errors import VkbdError
from vkbd.layout import load_layout
from vkbd.model.arm import ArmConfig
from vkbd.paths import default_layout_path
from vkbd.policy.actor import actor_state_from_sb3
from vkbd.policy.io import save_policy


class _SAC(SAC):
    """SB3's SAC with two switches for continuing from trained networks (a new stage, --init-from):

    - `warmup_with_policy`: fill the new replay buffer with the policy's own actions, not SB3's uniform
      random warm-up actions, which would throw the arms about and fill the buffer with that;
    - `freeze_actor`: critic warm-up — the critic first learns the new reward for the policy it already
      has, before the actor follows its gradient (an actor chasing a critic still fitted to the old reward
      degraded the stage-1 policy).
    """

    warmup_with_policy = False
    freeze_actor = False
    q_max: float | None = None  # the largest return an episode can earn (stage 2: the correct-key reward)

    def _setup_model(self) -> None:
        super()._setup_model()
        # Bound the bootstrapped targets by the largest return an episode can have. Without it the critics
        # drifted above it in stage 2 (actor loss -12 where no return exceeds +10) and each drift ended in a
        # collapse of the policy (96 % -> 6 % correct first hits within 30k steps).
        forward = self.critic_target.forward

        def bounded(obs, actions):
            qs = forward(obs, actions)
            return qs if self.q_max is None else tuple(q.clamp(max=self.q_max) for q in qs)

        self.critic_target.forward = bounded

    def _sample_action(self, learning_starts, action_noise=None, n_envs=1):
        return super()._sample_action(0 if self.warmup_with_policy else learning_starts, action_noise, n_envs)

    def _update_learning_rate(self, optimizers) -> None:
        super()._update_learning_rate(optimizers)
        if self.freeze_actor:
            for group in self.actor.optimizer.param_groups:
                group["lr"] = 0.0


DEFAULT_ENT_COEF = 0.1  # SB3's default of 1.0 pays so much entropy per step that the agent avoids ending episodes


class TrainConfig(BaseModel):
    """One training run. Defaults are what the shipped policies used (see their metadata.json)."""

    model_config = ConfigDict(extra="forbid")
    condition: Literal["mid-air", "surface"] = "mid-air"
    stages: list[Literal[1, 2]] = [1, 2]
    steps: dict[int, int] = {1: 600_000, 2: 400_000}  # env steps per stage
    layout: str = str(default_layout_path())
    corpus: str | None = None  # stage-2 text; None: the built-in corpus
    out: str = "runs/mid-air"
    seed: int = 0
    n_envs: int = 16
    gradient_steps: int = 2  # per vector step of n_envs env steps
    batch_size: int = 256
    learning_rate: float = 3e-4
    gamma: float = 0.99
    tau: float = 0.005
    buffer_size: int = 300_000
    learning_starts: int = 5_000
    # Initial entropy coefficient; None: what an --init-from policy ended with, else DEFAULT_ENT_COEF.
    ent_coef_init: float | None = None
    hidden: tuple[int, int] = (256, 256)
    noise: MotorNoise = MotorNoise()
    checkpoint_every_s: float = Field(300.0, gt=0)
    log_every_steps: int = 5_000
    torch_threads: int = 1
    stop_stage1_at_floor: bool = True  # stage 1 "until convergence": stop once at the key radius and > 90 %
    init_from: str | None = None  # start from another run's checkpoint (e.g. a shared stage-1 run)
    init_actor: str | None = None  # then replace its actor by this exported policy's
    activation_tau_s: float = Field(0.0, ge=0)  # muscle activation lag of the arm (ArmConfig), 0 = none
    critic_warmup_steps: int = 20_000  # stage >= 2 on trained networks: actor frozen this many env steps
    inherit_curriculum: bool = True  # --init-from a run that trained this stage: continue its tolerance
    snapshot_window: int = 200  # episodes behind a best-policy snapshot's success rate


# ---- checkpoint ---------------------------------------------------------------------------------

def _ckpt_dir(out: Path) -> Path:
    return out / "checkpoint"


def save_checkpoint(out: Path, model: SAC, state: dict) -> None:
    """Write into a fresh folder, then swap it in: a cut-off never leaves a half-written checkpoint."""
    final = _ckpt_dir(out)
    tmp = out / "checkpoint.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    nets = {"policy": model.policy.state_dict(),
            "actor_opt": model.actor.optimizer.state_dict(),
            "critic_opt": model.critic.optimizer.state_dict(),
            "log_ent_coef": model.log_ent_coef.detach().clone(),
            "ent_opt": model.ent_coef_optimizer.state_dict()}
    torch.save(nets, tmp / "nets.pt")
    rb = model.replay_buffer
    np.savez(tmp / "replay.npz", observations=rb.observations, next_observations=rb.next_observations,
             actions=rb.actions, rewards=rb.rewards, dones=rb.dones, timeouts=rb.timeouts,
             pos=np.array(rb.pos), full=np.array(rb.full))
    state = dict(state, num_timesteps=int(model.num_timesteps), n_updates=int(model._n_updates))
    (tmp / "state.json").write_text(json.dumps(state, indent=2))
    old = out / "checkpoint.old"
    shutil.rmtree(old, ignore_errors=True)
    if final.exists():
        final.rename(old)
    tmp.rename(final)
    shutil.rmtree(old, ignore_errors=True)


def load_checkpoint(ckpt: Path, model: SAC, with_buffer: bool = True) -> dict:
    nets = torch.load(ckpt / "nets.pt", weights_only=True)
    model.policy.load_state_dict(nets["policy"])
    model.actor.optimizer.load_state_dict(nets["actor_opt"])
    model.critic.optimizer.load_state_dict(nets["critic_opt"])
    with torch.no_grad():
        model.log_ent_coef.copy_(nets["log_ent_coef"])
    model.ent_coef_optimizer.load_state_dict(nets["ent_opt"])
    state = json.loads((ckpt / "state.json").read_text())
    if with_buffer:
        rb = model.replay_buffer
        with np.load(ckpt / "replay.npz", allow_pickle=False) as z:
            for name in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
                getattr(rb, name)[...] = z[name]
            rb.pos, rb.full = int(z["pos"]), bool(z["full"])
        model.num_timesteps = state["num_timesteps"]
        model._n_updates = state["n_updates"]
    return state


# ---- progress, log, curriculum ----------------------------------------------------------------

class StageCallback(BaseCallback):
    """Drives the curriculum, the log, the progress bar and periodic checkpoints."""

    def __init__(self, run: "Run"):
        super().__init__()
        self.run = run
        self.last_log = 0
        self.last_ckpt = time.monotonic()

    def _on_step(self) -> bool:
        run = self.run
        cur = run.batch.curriculum
        step = run.stage_steps()
        frozen = run.model.warmup_with_policy and step < run.cfg.critic_warmup_steps
        if run.model.freeze_actor and not frozen:
            run.log_event("critic warm-up over: the actor learns again")
        run.model.freeze_actor = frozen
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
        if run.stage == 1 and run.cfg.stop_stage1_at_floor and cur.at_floor and \
                len(cur.outcomes) >= cur.config.min_episodes and cur.success_rate > cur.config.success_threshold:
            run.log_event("stage 1 converged: tolerance at the key radius with > 90 % success")
            run.converged = True
            return False
        return step < run.cfg.steps[run.stage]


class Run:
    """State of one `vkbd train` invocation."""

    def __init__(self, cfg: TrainConfig, resume: bool, progress=None):
        self.cfg = cfg
        self.out = Path(cfg.out)
        self.progress = progress
        self.task_id = None
        self.layout = load_layout(cfg.layout)
        self.arm = ArmConfig(activation_tau_s=cfg.activation_tau_s)
        self.state: dict = {"stage_index": 0, "stage_start": 0, "stage_done": {}, "wall_s": 0.0,
                            "curriculum": {}, "success": {}, "config": cfg.model_dump(mode="json")}
        self.converged = False
        self.t0 = time.monotonic()
        self.wall0 = 0.0
        torch.set_num_threads(cfg.torch_threads)
        ckpt = _ckpt_dir(self.out)
        if resume and not ckpt.exists():
            raise VkbdError(f"--resume: no checkpoint in {ckpt}")
        if not resume and ckpt.exists():
            raise VkbdError(f"{self.out}: already holds a training run; use --resume to continue it or choose another --out")
        self.resume = resume
        if resume:
            self.state.update(json.loads((ckpt / "state.json").read_text()))
            self.wall0 = self.state["wall_s"]
            self._reopen_last_stage()
        self.stage = cfg.stages[self.state["stage_index"]] if self.state["stage_index"] < len(cfg.stages) else None
        self.model: SAC | None = None
        self.batch = None

    def _reopen_last_stage(self) -> None:
        """`--resume --steps N` on a finished run: continue its last stage up to N steps."""
        st, cfg = self.state, self.cfg
        if st["stage_index"] < len(cfg.stages):
            return
        last = str(cfg.stages[-1])
        done = st["stage_done"].get(last)
        if done and not done.get("run") and cfg.steps[int(last)] > done["steps"]:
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
        rate = self.rate()
        self.progress.update(self.task_id, completed=self.stage_steps(),
                             info=f"{rate:5.0f} steps/s  tol {cur.tolerance * 1000:6.1f} mm  success {cur.success_rate:5.1%}")

    def maybe_snapshot(self) -> None:
        """Keep the best policy of the last stage seen so far (smallest tolerance, then highest success over
        the last `snapshot_window` episodes), so a late collapse of SAC cannot take the result with it."""
        if self.stage != self.cfg.stages[-1]:
            return
        cur = self.batch.curriculum
        if len(cur.outcomes) < min(self.cfg.snapshot_window, cur.config.window):
            return
        score = (-round(cur.tolerance, 6), round(cur.success_rate, 4))
        best = self.state.get("best")
        if best is None or score > tuple(best["score"]):
            self.state["best"] = {"score": list(score), "step": self.stage_steps(), "tolerance_m": cur.tolerance,
                                  "success_rate": cur.success_rate}
            self.export(self.out / "best-policy", snapshot=self.state["best"])
            self.log_event(f"best policy so far: tolerance {cur.tolerance * 1000:.1f} mm, success {cur.success_rate:.1%}")

    def checkpoint(self) -> None:
        self.state["wall_s"] = self.wall_s()
        self.state["curriculum"][str(self.stage)] = self.batch.curriculum.state_dict()
        save_checkpoint(self.out, self.model, self.state)

    def continues_trained_networks(self, stage: int) -> bool:
        """A stage after the first, or any stage started --init-from: the networks already know something."""
        return stage != self.cfg.stages[0] or self.cfg.init_from is not None or \
            self.state.get("init_from") is not None

    # -- the run
    def build_model(self, stage: int) -> None:
        cfg = self.cfg
        task = TaskConfig(stage=stage, noise=cfg.noise)
        curriculum = make_curriculum(self.layout, stage)
        saved = self.state["curriculum"].get(str(stage))
        if saved:
            curriculum.load_state_dict(saved)
        seed = cfg.seed * 1000 + stage
        self.batch = make_batch(self.layout, cfg.condition, cfg.n_envs, task, cfg.corpus, curriculum, seed=seed,
                                arm=self.arm)
        env = TypingVecEnv(self.batch)
        if self.model is None:
            self.model = _SAC("MlpPolicy", env, learning_rate=cfg.learning_rate, buffer_size=cfg.buffer_size,
                             learning_starts=cfg.learning_starts, batch_size=cfg.batch_size, tau=cfg.tau,
                             gamma=cfg.gamma, train_freq=1, gradient_steps=cfg.gradient_steps,
                             ent_coef=f"auto_{cfg.ent_coef_init or DEFAULT_ENT_COEF}", policy_kwargs=dict(net_arch=list(cfg.hidden)),
                             seed=seed, device="cpu", verbose=0)
        else:
            # New stage: new reward, so a new replay buffer; networks and optimisers carry over.
            self.model.set_env(env)
            self.model.replay_buffer.reset()
            self.model._last_obs = None
        self.model.warmup_with_policy = self.continues_trained_networks(stage)
        self.model.q_max = task.reach_bonus if stage == 1 else task.reward_correct

    def execute(self) -> dict:
        cfg = self.cfg
        self.out.mkdir(parents=True, exist_ok=True)
        (self.out / "config.json").write_text(json.dumps(cfg.model_dump(mode="json"), indent=2))
        while self.state["stage_index"] < len(cfg.stages):
            self.stage = cfg.stages[self.state["stage_index"]]
            first_build = self.model is None
            self.build_model(self.stage)
            if first_build and self.resume:
                load_checkpoint(_ckpt_dir(self.out), self.model)
            elif first_build and cfg.init_from and not (Path(cfg.init_from) / "checkpoint" / "nets.pt").is_file():
                self.init_from_policy(Path(cfg.init_from))
            elif first_build and cfg.init_from:
                init_state = load_checkpoint(Path(cfg.init_from) / "checkpoint", self.model, with_buffer=False)
                self.state["init_from"] = cfg.init_from
                # The stages done there are part of this policy's history (metadata: steps per stage).
                for s, done in init_state.get("stage_done", {}).items():
                    if int(s) not in cfg.stages:
                        self.state["stage_done"][s] = dict(done, run=done.get("run", cfg.init_from),
                                                           condition=done.get("condition", init_state["config"]["condition"]),
                                                           noise=done.get("noise", init_state["config"].get("noise")))
                self.state["wall_s_init_from"] = init_state.get("wall_s", 0.0)
                self.state["init_from_steps"] = init_state.get("num_timesteps", 0)
                inherited = init_state.get("curriculum", {}).get(str(self.stage))
                if cfg.inherit_curriculum and inherited:
                    self.inherit_tolerance(inherited["tolerance"])
            if first_build and not self.resume and cfg.init_actor:
                self.replace_actor(Path(cfg.init_actor))
            if not self.resume:  # a fresh stage starts counting here; a resumed one kept its start
                self.state["stage_start"] = int(self.model.num_timesteps)
            self.stage_t0 = time.monotonic()
            self._stage_t0_steps = self.stage_steps()
            remaining = cfg.steps[self.stage] - self.stage_steps()
            if self.progress is not None:
                if self.task_id is not None:
                    self.progress.remove_task(self.task_id)
                self.task_id = self.progress.add_task(f"stage {self.stage}", total=cfg.steps[self.stage],
                                                      completed=self.stage_steps(), info="")
            self.log_event(f"start ({remaining} steps to go)")
            interrupted = False
            try:
                if remaining > 0:
                    self.model.learn(total_timesteps=remaining, callback=StageCallback(self),
                                     reset_num_timesteps=False, log_interval=None)
            except KeyboardInterrupt:
                interrupted = True
            cur = self.batch.curriculum
            self.state["success"][str(self.stage)] = cur.success_rate
            if interrupted:
                self.checkpoint()
                self.log_event("interrupted: checkpoint saved")
                raise KeyboardInterrupt
            self.state["stage_done"][str(self.stage)] = {
                "steps": self.stage_steps(), "tolerance_m": cur.tolerance, "success_rate": cur.success_rate,
                "converged": self.converged, "noise": cfg.noise.model_dump()}
            self.log_row()
            self.state["stage_index"] += 1
            self.state["stage_start"] = int(self.model.num_timesteps)
            self.state["curriculum"][str(self.stage)] = cur.state_dict()
            self.checkpoint()
            self.resume = False
            self.converged = False
        self.export()
        return self.state

    def load_actor(self, directory: Path, option: str):
        """An exported policy's weights into SB3's actor (the same network; see vkbd.policy.actor)."""
        from vkbd.policy.io import load_policy

        policy = load_policy(directory)
        missing, unexpected = self.model.actor.load_state_dict(policy.actor.state_dict(), strict=False)
        if unexpected or any(not k.startswith("features_extractor") for k in missing):
            raise VkbdError(f"{option} {directory}: actor does not fit this network ({missing or unexpected})")
        return policy

    def inherit_tolerance(self, tolerance: float) -> None:
        """Continue the tolerance a run started from had reached in this stage (fresh 20k-step spacing)."""
        cur = self.batch.curriculum
        cur.tolerance, cur.last_change = float(tolerance), 0
        self.state["inherited_tolerance_m"] = cur.tolerance

    def init_from_policy(self, directory: Path) -> None:
        """Fine-tune an exported policy (e.g. a shipped one, under other noise or the other condition): its
        actor, fresh critics that learn during the critic warm-up, its entropy coefficient if it recorded
        one, and the tolerance it reached in this stage."""
        cfg = self.cfg
        policy = self.load_actor(directory, "--init-from")
        meta = policy.metadata
        ent = cfg.ent_coef_init or meta.get("ent_coef", DEFAULT_ENT_COEF)
        with torch.no_grad():
            self.model.log_ent_coef.fill_(float(np.log(ent)))
        self.state["init_from"] = str(directory)
        self.state["init_from_policy"] = {"name": policy.name, "condition": meta["condition"],
                                          "noise": meta.get("noise"), "ent_coef": float(ent)}
        for s, done in meta.get("stages", {}).items():
            if int(s) != self.stage:
                self.state["stage_done"][s] = dict(done, run=done.get("run", str(directory)),
                                                   condition=done.get("condition", meta["condition"]),
                                                   noise=done.get("noise", meta.get("noise")))
        self.state["wall_s_init_from"] = meta.get("wall_s_including_init_from", meta.get("wall_s", 0.0))
        # env steps behind that policy: the stages its own run trained, plus what that run started from
        self.state["init_from_steps"] = sum(int(d.get("steps", 0)) for d in meta.get("stages", {}).values()
                                            if "run" not in d) + int(meta.get("init_from_steps", 0))
        inherited = meta.get("stages", {}).get(str(self.stage))
        if cfg.inherit_curriculum and inherited and "tolerance_m" in inherited:
            self.inherit_tolerance(inherited["tolerance_m"])

    def replace_actor(self, directory: Path) -> None:
        """--init-actor: another policy's actor on top of --init-from's critics (a fresh Adam for it). The
        critics know the task; the critic warm-up fits them to the new actor before it learns."""
        policy = self.load_actor(directory, "--init-actor")
        self.model.actor.optimizer = type(self.model.actor.optimizer)(self.model.actor.parameters(),
                                                                      lr=self.cfg.learning_rate)
        meta = policy.metadata
        self.state["init_actor"] = {"policy": str(directory), "name": policy.name, "condition": meta["condition"],
                                    "noise": meta.get("noise"), "stages": meta.get("stages"),
                                    "init_from_steps": meta.get("init_from_steps", 0)}

    def export(self, directory: Path | None = None, snapshot: dict | None = None) -> Path:
        """Actor-only policy + metadata into DIR/policy (what `policies/<condition>/` ships)."""
        import mujoco
        import stable_baselines3

        cfg = self.cfg
        meta = {
            "format": "vkbd-policy/1",
            "condition": cfg.condition,
            "layout": self.layout.name,
            "obs_dim": 24, "act_dim": 7, "hidden": list(cfg.hidden),
            "stages": self.state["stage_done"],
            "init_from": self.state.get("init_from"),
            "noise": cfg.noise.model_dump(),
            "arm": self.arm.model_dump(mode="json", include={"armature", "damping", "activation_tau_s"}),
            "control_dt_s": TaskConfig().control_dt_s,
            "seed": cfg.seed,
            "n_envs": cfg.n_envs, "gradient_steps": cfg.gradient_steps,
            "wall_s": round(self.wall_s(), 1),
            "wall_s_including_init_from": round(self.wall_s() + self.state.get("wall_s_init_from", 0.0), 1),
            "versions": {"vkbd": __version__, "mujoco": mujoco.__version__,
                         "stable-baselines3": stable_baselines3.__version__, "torch": torch.__version__},
        }
        stages = {k: dict(v) for k, v in self.state["stage_done"].items()}
        if snapshot is not None:  # a mid-stage snapshot: its own step, tolerance and success
            stages[str(self.stage)] = {"steps": snapshot["step"], "tolerance_m": snapshot["tolerance_m"],
                                       "success_rate": snapshot["success_rate"], "snapshot": True,
                                       "noise": cfg.noise.model_dump()}
        meta["stages"] = stages
        meta["learning_rate"], meta["gamma"] = cfg.learning_rate, cfg.gamma
        meta["ent_coef"] = float(self.model.log_ent_coef.detach().exp())  # lets a fine-tune start where this ended
        if self.state.get("init_from_policy"):
            meta["init_from_policy"] = self.state["init_from_policy"]
        if self.state.get("init_actor"):
            meta["init_actor"] = self.state["init_actor"]  # where the actor came from (--init-actor)
        if self.state.get("init_from_steps"):
            meta["init_from_steps"] = self.state["init_from_steps"]  # env steps of the run it started from
        if self.state.get("inherited_tolerance_m") is not None:
            meta["inherited_tolerance_m"] = self.state["inherited_tolerance_m"]
        return save_policy(directory or self.out / "policy", actor_state_from_sb3(self.model.actor), meta)


def train(cfg: TrainConfig, resume: bool = False, progress=None) -> dict:
    return Run(cfg, resume, progress).execute()
