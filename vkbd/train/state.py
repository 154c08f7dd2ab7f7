"""What a run carries from one process to the next: RUN/checkpoint/state.json, typed.

The JSON stays as checkpoints have always held it (stage numbers as string keys, a key only once its
value exists, keys this version does not know kept), so every run on disk resumes.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from pydantic import BaseModel, ConfigDict

if TYPE_CHECKING:
    from vkbd.train.config import TrainConfig


def rank(tolerance_m: float, success_rate: float) -> tuple[float, float]:
    """The one order of policies, larger is better: the smaller tolerance first, then the higher success
    rate. Rounded so that float noise between equal results decides nothing."""
    return -round(tolerance_m, 6), round(success_rate, 4)


class _Record(BaseModel):
    model_config = ConfigDict(extra="allow")

    def to_json(self) -> dict:
        return self.model_dump(mode="json", exclude_unset=True)


class StageResult(_Record):
    """A stage as a run records it: at its end, or (`snapshot`) at a best-so-far point within it."""

    steps: int
    tolerance_m: float
    success_rate: float
    converged: bool | None = None
    snapshot: bool | None = None
    wall_s: float | None = None  # the stage's own wall time
    run: str | None = None  # the run that trained it, when it was another (--init-from)


class Snapshot(_Record):
    """The best policy of the last stage so far, as exported to RUN/best-policy."""

    score: list[float]  # its rank(), as state.json has always recorded it
    steps: int
    tolerance_m: float
    success_rate: float
    wall_s: float  # the run's wall time when it was taken
    typing_accuracy: float | None = None  # its score on the fixed typing test, when it took one

    @classmethod
    def take(cls, steps: int, tolerance_m: float, success_rate: float, wall_s: float,
             typing_accuracy: float | None = None) -> "Snapshot":
        return cls(score=list(rank(tolerance_m, success_rate)), steps=steps, tolerance_m=tolerance_m,
                   success_rate=success_rate, wall_s=round(wall_s, 1), typing_accuracy=typing_accuracy)

    def beats(self, other: Snapshot | StageResult, other_accuracy: float | None = None) -> bool:
        """Ranks above `other`: another snapshot, or the policy a stage ended with. At equal tolerance
        two policies that both took the typing test compare by it, otherwise by the window's success."""
        theirs = other_accuracy if other_accuracy is not None else getattr(other, "typing_accuracy", None)
        if self.typing_accuracy is not None and theirs is not None and \
                round(self.tolerance_m, 6) == round(other.tolerance_m, 6):
            return round(self.typing_accuracy, 4) > round(theirs, 4)
        return rank(self.tolerance_m, self.success_rate) > rank(other.tolerance_m, other.success_rate)


class RunState(_Record):
    """Where a run stands: the stage under way, what the finished ones reached, the curricula, the clock."""

    stage_index: int = 0  # into config.stages; len(config.stages) once all are done
    stage_start: int = 0  # the step count at which the stage under way started
    stage_done: dict[str, StageResult] = {}
    wall_s: float = 0.0
    curriculum: dict[str, dict] = {}  # Curriculum.state_dict() per stage
    config: dict  # TrainConfig, as JSON
    init_from: str | None = None
    stage_wall_start: float = 0.0  # the run's wall time when the stage under way started
    best: Snapshot | None = None
    window_best: Snapshot | None = None  # with the typing test: the best by the window alone (proposes)
    last_test_step: int | None = None  # with the typing test: the stage step of the last one taken
    num_timesteps: int | None = None  # these two as save_checkpoint wrote them
    n_updates: int | None = None

    @classmethod
    def fresh(cls, cfg: TrainConfig) -> "RunState":
        return cls(stage_index=0, stage_start=0, stage_done={}, wall_s=0.0, curriculum={},
                   config=cfg.model_dump(mode="json"), stage_wall_start=0.0)

    @classmethod
    def resumed(cls, saved: dict, cfg: TrainConfig) -> "RunState":
        """A checkpoint's state, continued with `cfg`; `--resume --steps N` on a finished run reopens its
        last stage, to continue it up to N steps."""
        state = cls.model_validate({**cls.fresh(cfg).to_json(), **saved, "config": cfg.model_dump(mode="json")})
        last = str(cfg.stages[-1])
        done = state.stage_done.get(last)
        if state.stage_index >= len(cfg.stages) and done and cfg.steps[int(last)] > done.steps:
            state.stage_index = len(cfg.stages) - 1
            state.stage_start = state.num_timesteps - done.steps
            del state.stage_done[last]
        return state

    def stage(self, cfg: TrainConfig) -> int | None:
        """The stage under way, None once all are done."""
        return cfg.stages[self.stage_index] if self.stage_index < len(cfg.stages) else None
