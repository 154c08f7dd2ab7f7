"""Save and load shipped policies: `actor.safetensors` + `metadata.json` (sha256-checked, no code run).

Two digests guard a policy: `sha256` of the weights, and `behaviour_sha256` of the metadata fields that
change how the policy behaves when simulated (arm and motor, noise, control period, observation layout,
network shape). An edit to either is refused: the same policy id must always type the same way.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file

from vkbd.errors import VkbdError
from vkbd.files import atomic_path, atomic_write, sha256_of
from vkbd.policy.actor import Actor

WEIGHTS = "actor.safetensors"
METADATA = "metadata.json"
BEHAVIOUR_FIELDS = ("arm", "noise", "control_dt_s", "obs_layout", "obs_dim", "act_dim", "hidden", "task")


def behaviour_sha256(meta: dict) -> str:
    """Digest of the fields that change behaviour (canonical JSON; absent fields count as absent)."""
    fields = {k: meta[k] for k in BEHAVIOUR_FIELDS if k in meta}
    return hashlib.sha256(json.dumps(fields, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def save_policy(directory: str | Path, actor_state: dict[str, torch.Tensor], metadata: dict) -> Path:
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    weights = directory / WEIGHTS
    with atomic_path(weights) as tmp:
        save_file(actor_state, str(tmp))
    meta = dict(metadata)
    meta["weights_file"] = WEIGHTS
    meta["sha256"] = sha256_of(weights)
    meta["behaviour_sha256"] = behaviour_sha256(meta)
    with atomic_write(directory / METADATA) as fh:
        json.dump(meta, fh, indent=2)
        fh.write("\n")
    return directory


class LoadedPolicy:
    def __init__(self, actor: Actor, metadata: dict, directory: Path):
        self.actor, self.metadata, self.directory = actor, metadata, directory

    def arm(self):
        """The arm the policy was trained with. Metadata without an arm: the first policies' joint damping;
        without a motor: the paper's instant motors; without a contact time constant, on the surface: MuJoCo's default."""
        from vkbd.model.arm import INSTANT, LEGACY_CONTACT_TIMECONST_S, LEGACY_DAMPING, ArmConfig

        recorded = dict(self.metadata.get("arm", {"damping": LEGACY_DAMPING}))
        if float(recorded.pop("activation_tau_s", 0.0) or 0.0) > 0:
            raise VkbdError(f"{self.directory}: trained with a first-order activation lag, which this vkbd "
                            "no longer simulates; retrain it")
        recorded.setdefault("motor", INSTANT.model_dump())
        if self.metadata.get("condition") == "surface":  # mid-air keys take no contact parameters of the arm
            recorded.setdefault("contact_timeconst_s", LEGACY_CONTACT_TIMECONST_S)
        try:
            return ArmConfig(**recorded)
        except ValueError as exc:
            raise VkbdError(f"{self.directory / METADATA}: field 'arm': {_first_error(exc)}") from None

    @property
    def obs_layout(self) -> str:
        """'v1' (the paper's 24 values) for policies that recorded none."""
        return self.metadata.get("obs_layout", "v1")

    @property
    def condition(self) -> str:
        return self.metadata["condition"]

    @property
    def name(self) -> str:
        return f"{self.directory.name}@{self.metadata['sha256'][:8]}"


def read_metadata(directory: str | Path) -> dict:
    """An exported policy's metadata, with the fields every policy has (its condition, its weights' sha256),
    without loading the weights."""
    meta_path = Path(directory) / METADATA
    if not meta_path.is_file():
        raise VkbdError(f"{directory}: not a policy directory (no {METADATA}); train one with 'vkbd train'")
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise VkbdError(f"{meta_path}: damaged metadata ({exc})") from None
    for field in ("condition", "sha256"):
        if field not in meta:
            raise VkbdError(f"{meta_path}: metadata has no '{field}'")
    return meta


def load_policy(directory: str | Path, condition: str | None = None) -> LoadedPolicy:
    """Load an exported policy; checks its sha256 and (if given) that it was trained for `condition`."""
    directory = Path(directory)
    meta_path, weights = directory / METADATA, directory / WEIGHTS
    meta = read_metadata(directory)
    if not weights.is_file():
        raise VkbdError(f"{weights}: policy weights missing")
    if "behaviour_sha256" in meta and behaviour_sha256(meta) != meta["behaviour_sha256"]:
        raise VkbdError(f"{meta_path}: the fields that set its behaviour ({', '.join(BEHAVIOUR_FIELDS)}) were "
                        "edited after training (behaviour_sha256 does not match); retrain instead of editing")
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


def _first_error(exc: ValueError) -> str:
    errors = getattr(exc, "errors", None)
    if callable(errors):
        e = errors()[0]
        return f"{'.'.join(str(x) for x in e['loc'])}: {e['msg']}"
    return str(exc)
