"""The policy a run ships: SAC's actor alone, with the metadata that reproduces it (what `policies/` holds)."""

from __future__ import annotations

from pathlib import Path

from stable_baselines3 import SAC

from vkbd.layout.schema import Layout
from vkbd.policy.actor import actor_state_from_sb3
from vkbd.policy.io import save_policy
from vkbd.train.config import TrainConfig
from vkbd.train.metadata import policy_metadata
from vkbd.train.state import RunState, Snapshot, StageResult


def export_policy(directory: Path, cfg: TrainConfig, layout: Layout, model: SAC, state: RunState, wall_s: float,
                  snapshot: Snapshot | None = None, parent_command: list[str] | None = None) -> Path:
    """DIR/actor.safetensors + DIR/metadata.json. A snapshot is taken within the stage under way, and the
    policy records that stage as the snapshot saw it."""
    stages = {k: v.to_json() for k, v in state.stage_done.items()}
    if snapshot is not None:
        stages[str(cfg.stages[state.stage_index])] = StageResult(
            steps=snapshot.steps, tolerance_m=snapshot.tolerance_m, success_rate=snapshot.success_rate,
            snapshot=True, wall_s=round(wall_s - state.stage_wall_start, 1)).to_json()
    meta = policy_metadata(config=cfg.model_dump(mode="json"), condition=cfg.condition,
                           layout_name=f"pointing-lab on {layout.name}" if cfg.lab else layout.name,
                           press=layout.press.model_dump(mode="json"),
                           arm=cfg.arm, task=cfg.task(2), hidden=cfg.hidden, stages=stages, wall_s=wall_s,
                           seed=cfg.seed, ent_coef=float(model.log_ent_coef.detach().exp()),
                           snapshot=snapshot.to_json() if snapshot else None, parent_command=parent_command)
    return save_policy(directory, actor_state_from_sb3(model.actor), meta)
