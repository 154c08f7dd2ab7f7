"""Save and load shipped policies: `actor.safetensors` + `metadata.json` (sha256-checked, no code run)."""

from __future__ import annotations

import json
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file

from vkbd.errors import VkbdError
from vkbd.paths import atomic_path, atomic_write, sha256_of
from vkbd.policy.actor import Actor

WEIGHTS = "actor.safetensors"
METADATA = "metadata.json"


def save_policy(directory: str | Path, actor_state: dict[str, torch.Tensor], metadata: dict) -> Path:
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    weights = directory / WEIGHTS
    with atomic_path(weights) as tmp:
        save_file(actor_state, str(tmp))
    meta = dict(metadata)
    meta["weights_file"] = WEIGHTS
    meta["sha256"] = sha256_of(weights)
    with atomic_write(directory / METADATA) as fh:
        json.dump(meta, fh, indent=2)
        fh.write("\n")
    return directory


class LoadedPolicy:
    def __init__(self, actor: Actor, metadata: dict, directory: Path):
        self.actor, self.metadata, self.directory = actor, metadata, directory

    def arm(self):
        """The arm the policy was trained with (its metadata's joint dynamics over today's defaults)."""
        from vkbd.model.arm import LEGACY_DAMPING, ArmConfig

        recorded = self.metadata.get("arm", {"damping": LEGACY_DAMPING})
        return ArmConfig(**recorded)

    @property
    def condition(self) -> str:
        return self.metadata["condition"]

    @property
    def name(self) -> str:
        return f"{self.directory.name}@{self.metadata['sha256'][:8]}"


def load_policy(directory: str | Path, condition: str | None = None) -> LoadedPolicy:
    """Load an exported policy; checks its sha256 and (if given) that it was trained for `condition`."""
    directory = Path(directory)
    meta_path, weights = directory / METADATA, directory / WEIGHTS
    if not meta_path.is_file():
        raise VkbdError(f"{directory}: not a policy directory (no {METADATA}); train one with 'vkbd train'")
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise VkbdError(f"{meta_path}: damaged metadata ({exc})") from None
    for field in ("condition", "sha256"):
        if field not in meta:
            raise VkbdError(f"{meta_path}: metadata has no '{field}'")
    if not weights.is_file():
        raise VkbdError(f"{weights}: policy weights missing")
    actual = sha256_of(weights)
    if actual != meta["sha256"]:
        raise VkbdError(f"{weights}: sha256 {actual[:12]}… does not match metadata ({meta['sha256'][:12]}…): "
                        "the policy file is damaged or was replaced")
    if condition is not None and meta["condition"] != condition:
        raise VkbdError(f"{directory}: policy was trained for condition '{meta['condition']}', not '{condition}'")
    try:
        state = load_file(str(weights))
        hidden = tuple(meta.get("hidden", (256, 256)))
        actor = Actor(meta.get("obs_dim", 24), meta.get("act_dim", 7), hidden)
        actor.load_state_dict(state)
    except Exception as exc:  # safetensors/torch raise various types for damaged files
        raise VkbdError(f"{weights}: cannot load policy weights ({type(exc).__name__}: {exc})") from None
    actor.eval()
    return LoadedPolicy(actor, meta, directory)
