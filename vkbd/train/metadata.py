"""The one place that writes a trained policy's metadata.json (read back by vkbd.policy.io).

It records what reproduces the policy (the command line, the whole config, versions, machine) and what
it was trained on (arm, motor, noise, task, observation layout), per stage and in total.
"""

from __future__ import annotations

import os
import sys

import mujoco
import stable_baselines3
import torch

from vkbd import __version__
from vkbd.env.core import TaskConfig, obs_size
from vkbd.model.arm import ArmConfig

FORMAT = "vkbd-policy/2"


def command_line() -> list[str]:
    """How this process was started, as the user typed it (`vkbd train ...`)."""
    argv = list(sys.argv)
    if argv and os.path.basename(argv[0]) in ("vkbd", "__main__.py"):
        argv[0] = "vkbd"
    return argv


def policy_metadata(*, config: dict, condition: str, layout_name: str, press: dict, arm: ArmConfig, task: TaskConfig,
                    hidden, stages: dict, wall_s: float, seed: int, ent_coef: float,
                    snapshot: dict | None = None, parent_command: list[str] | None = None) -> dict:
    meta = {
        "format": FORMAT,
        "condition": condition,
        "layout": layout_name,
        "press": press,  # how the training keyboard detected a press (docs/layouts.md#key-presses)
        "obs_layout": task.obs_layout,
        "obs_dim": obs_size(task), "act_dim": 7, "hidden": list(hidden),
        "arm": arm.model_dump(mode="json"),
        "noise": task.noise.model_dump(),
        "control_dt_s": task.control_dt_s,
        # the stage-2 task the policy types with (rewards, episode length), not the geometry it trained on
        # (start_motor only when held, sensory_delay_s and efference_steps only when not zero, target_size
        # only when the zone, effort_weight only when not zero: a record without them means rest, no delay,
        # no efference copies, the drawn key and no effort cost, as every earlier policy trained)
        "task": task.model_dump(mode="json", include={"episode_s", "reward_step", "reward_correct",
                                                      "reward_wrong", "ready_height_m", "reset_noise_deg"}
                                | ({"start_motor"} if task.start_motor != "rest" else set())
                                | ({"sensory_delay_s"} if any(task.sensory_delay_s) else set())
                                | ({"efference_steps"} if task.efference_steps else set())
                                | ({"target_size"} if task.target_size != "drawn" else set())
                                | ({"effort_weight"} if task.effort_weight else set())),
        "seed": seed,
        "stages": stages,
        "wall_s": round(wall_s, 1),
        "ent_coef": ent_coef,
        "command": command_line(),
        "config": config,
        "machine": {"cpu_count": os.cpu_count(), "torch_threads": torch.get_num_threads()},
        "versions": {"vkbd": __version__, "mujoco": mujoco.__version__, "python": sys.version.split()[0],
                     "stable-baselines3": stable_baselines3.__version__, "torch": torch.__version__},
    }
    if config.get("algorithm") == "crossq":
        import sb3_contrib

        meta["versions"]["sb3-contrib"] = sb3_contrib.__version__
    if parent_command:
        meta["parent_command"] = parent_command
    if snapshot is not None:
        meta["snapshot"] = snapshot
    return meta
