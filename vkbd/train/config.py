"""What one training run is: `TrainConfig`, every hyper-parameter with its default and its checks.

`vkbd train` states these defaults in its help and leaves the checks to this model, so the two cannot
drift apart; the module loads no learning library, so the command line builds its help without one.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, PositiveInt, field_validator

from vkbd.env.core import ObsLayout, TaskConfig, check_passage_chars
from vkbd.env.noise import MotorNoise
from vkbd.model.arm import ArmConfig

# Key pitch and key size each 0.6-1.4 x the layout's, keys never larger than the pitch allows: 15 keyboards.
SCALES = (0.6, 0.8, 1.0, 1.2, 1.4)
TRAINING_KEYBOARDS = tuple((pitch, size) for pitch in SCALES for size in SCALES if size <= pitch)


class TrainConfig(BaseModel):
    """One training run: every hyper-parameter, the arm, the noise, the seed (recorded in the policy)."""

    model_config = ConfigDict(extra="forbid")
    condition: Literal["mid-air", "surface"] = "mid-air"
    lab: bool = False  # train on the pointing lab (vkbd.env.pointing) on the layout's plane instead of typing
    stages: list[Literal[1, 2]] = [1, 2]
    steps: dict[int, PositiveInt] = {1: 400_000, 2: 1_200_000}  # env steps per stage (stage 1 stops at convergence)
    layout: str | None = None  # layout JSON; None: the shipped study keyboard (no machine path recorded)
    corpus: str | None = None  # stage-2 text; None: the built-in corpus
    out: str = "runs/mid-air"
    seed: int = 0
    arm: ArmConfig = ArmConfig()
    noise: MotorNoise | None = None  # None: the actuator's own (MotorNoise.for_actuator)
    reward_step: float = -0.1
    effort_weight: float = Field(0.0, ge=0)  # -weight x sum of squared commands per step (TaskConfig)
    # share of phrases that start anywhere in the joint ranges, motors anywhere in theirs (docs/training.md)
    reset_spread: float = Field(0.0, ge=0, le=1)
    # the stages whose phrases may start spread: stage 1's distance reward pays every step of the way
    # back, stage 2's hit reward only once a key is hit (docs/decisions.md)
    reset_spread_stages: list[Literal[1, 2]] = [1, 2]
    # stage 2: what ends an episode: a press (the paper), its release, or the phrase (docs/decisions.md)
    episode_end: Literal["press", "release", "phrase"] = "press"
    # the motors at a phrase start: at rest (the arm falls) or holding the posture (docs/decisions.md)
    start_motor: Literal["rest", "hold"] = "rest"
    # the stages whose phrases start so (the others at rest): stage 1's reach is helped by the fall
    start_motor_stages: list[Literal[1, 2]] = [1, 2]
    # stage-2 passage lengths (characters): the paper's 20-100; a simulated hand types about 9-20 (docs/decisions.md)
    passage_chars: tuple[PositiveInt, PositiveInt] = (20, 100)
    # (proprioception, vision): how late the arm's joint state and fingertip reach the policy (s)
    sensory_delay_s: tuple[float, float] = (0.0, 0.0)
    # how many of its last commands the policy sees (efference copies: with a delay, what a forward model needs)
    efference_steps: int = Field(0, ge=0)
    # the target size the policy is shown: the drawn key, or the zone the keyboard's press rule accepts
    target_size: Literal["drawn", "zone"] = "drawn"
    obs_layout: ObsLayout = "v2"
    # keyboard geometry per phrase: (pitch, key size) scales of the layout (docs/training.md)
    keyboard_scales: tuple[tuple[float, float], ...] = TRAINING_KEYBOARDS
    curriculum_interval_steps: int = Field(5_000, gt=0)  # at most one tolerance step per this many env steps
    # the learner: SB3's SAC, or CrossQ (sb3-contrib: batch renormalisation, no target networks;
    # Bhatt et al. 2024), read and exported the same way
    algorithm: Literal["sac", "crossq"] = "sac"
    n_envs: int = Field(16, gt=0)
    # learner updates per vector step of n_envs env steps, per stage (an int: the same for both)
    gradient_steps: dict[int, PositiveInt] = {1: 2, 2: 2}
    batch_size: int = Field(256, gt=0)
    learning_rate: float = Field(3e-4, gt=0)
    gamma: float = Field(0.99, gt=0, lt=1)
    tau: float = Field(0.005, gt=0, le=1)
    buffer_size: int = Field(300_000, gt=0)
    learning_starts: int = Field(5_000, ge=0)
    # SB3's default initial entropy coefficient of 1.0 pays so much entropy per step that the agent avoids
    # ending episodes; auto-tuned from here.
    ent_coef_init: float = Field(0.1, gt=0)
    # 128 x 128 (the shipped mid-air policy): 1.8x cheaper updates; on the surface stage 1 lagged (docs/decisions.md)
    hidden: tuple[PositiveInt, PositiveInt] = (256, 256)
    critic_hidden: tuple[PositiveInt, PositiveInt] | None = None  # None: the critics as wide as the actor
    checkpoint_every_s: float = Field(300.0, gt=0)
    log_every_steps: int = Field(5_000, gt=0)
    torch_threads: int = Field(1, gt=0)
    stop_stage1_at_floor: bool = True  # stage 1 "until convergence": stop once at the key radius and > 90 %
    # the last stage stops once its kept snapshot has a perfect score at the floor: nothing later can be kept
    stop_at_perfect_snapshot: bool = True
    init_from: str | None = None  # --stage 2 only: the checkpoint of a run that trained stage 1
    critic_warmup_steps: int = Field(20_000, ge=0)  # stage 2: actor frozen this many env steps
    snapshot_window: int = Field(200, gt=0)  # episodes behind a best-policy snapshot's success rate
    # last stage, at the curriculum's floor: score candidate snapshots by typing this many built-in phrases
    # (vkbd.train.evaluation) instead of by the window's success; 0: the window alone
    snapshot_eval_phrases: int = Field(0, ge=0, le=30)
    snapshot_eval_every_steps: int = Field(50_000, gt=0)  # ... and score one at least this often

    _passage_range = field_validator("passage_chars")(lambda cls, v: check_passage_chars(v))

    @field_validator("gradient_steps", mode="before")
    @classmethod
    def _gradient_steps_per_stage(cls, v):
        """A run configured before the per-stage form (config.json) gave one count for both stages."""
        return {1: v, 2: v} if isinstance(v, int) and not isinstance(v, bool) else v

    def noise_model(self) -> MotorNoise:
        return self.noise or MotorNoise.for_actuator(self.arm.motor.actuator, control_dt_s=0.02)

    def task(self, stage: int) -> TaskConfig:
        return TaskConfig(stage=stage, noise=self.noise_model(), reward_step=self.reward_step,
                          effort_weight=self.effort_weight,
                          obs_layout=self.obs_layout, keyboard_scales=self.keyboard_scales,
                          reset_spread=self.reset_spread if stage in self.reset_spread_stages else 0.0,
                          count_misses=self.lab, episode_end=self.episode_end, passage_chars=self.passage_chars,
                          sensory_delay_s=self.sensory_delay_s, efference_steps=self.efference_steps, target_size=self.target_size,
                          start_motor=self.start_motor if stage in self.start_motor_stages else "rest")
