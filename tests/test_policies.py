"""The shipped policies: they load (sha256, condition), carry their metadata, and type."""

import json
import shutil

import pytest

from conftest import ROOT
from vkbd.errors import VkbdError
from vkbd.layout import default_layout
from vkbd.paths import shipped_policy_dir
from vkbd.policy.io import load_policy
from vkbd.simulate.engine import SimConfig, simulate

CONDITIONS = ["mid-air", "surface"]


@pytest.mark.parametrize("condition", CONDITIONS)
def test_shipped_policy_metadata(condition):
    directory = shipped_policy_dir(condition)
    assert directory == ROOT / "policies" / condition
    pol = load_policy(directory, condition)
    meta = pol.metadata
    assert meta["condition"] == condition and meta["layout"] == "dudley2019-hex"
    for stage in ("1", "2"):
        done = meta["stages"][stage]
        assert done["steps"] > 0 and 0 <= done["success_rate"] <= 1 and done["tolerance_m"] >= 0
    assert {"signal_sd", "constant_sd"} <= set(meta["noise"]) and isinstance(meta["seed"], int)
    assert {"vkbd", "mujoco", "stable-baselines3", "torch"} <= set(meta["versions"])
    assert (directory / "actor.safetensors").stat().st_size < 5_000_000
    from vkbd.model.arm import ArmConfig

    assert pol.arm() == ArmConfig()  # trained (stage 2) on today's arm model


@pytest.mark.parametrize("condition", CONDITIONS)
def test_shipped_policy_types_a_short_phrase(condition):
    touches, table = simulate(default_layout(), ["the cat sat"], shipped_policy_dir(condition),
                              SimConfig(condition=condition, seed=0, workers=1, repeats=2))
    assert len(table) == 2
    assert (table["n_touches"] >= 8).all()  # it types, rather than timing out on most characters
    assert table["iki_ms"].between(100, 1500).all()
    assert (touches["key"] == touches["intended"]).mean() > 0.4  # chance is 1 in 31


def test_loading_checks_condition_and_integrity(tmp_path):
    with pytest.raises(VkbdError, match="trained for condition 'mid-air', not 'surface'"):
        load_policy(shipped_policy_dir("mid-air"), "surface")
    copy = tmp_path / "p"
    shutil.copytree(shipped_policy_dir("mid-air"), copy)
    meta = json.loads((copy / "metadata.json").read_text())
    meta["sha256"] = "0" * 64
    (copy / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(VkbdError, match="does not match metadata"):
        load_policy(copy)
    (copy / "metadata.json").write_text("{not json")
    with pytest.raises(VkbdError, match="damaged metadata"):
        load_policy(copy)
    with pytest.raises(VkbdError, match="not a policy directory"):
        load_policy(tmp_path)


def test_policy_remembers_the_arm_it_was_trained_with(tmp_path):
    from vkbd.model.arm import LEGACY_DAMPING, ArmConfig
    from vkbd.policy.actor import Actor
    from vkbd.policy.io import LoadedPolicy

    legacy = LoadedPolicy(Actor(), {"condition": "mid-air"}, tmp_path)
    assert legacy.arm().damping == LEGACY_DAMPING != ArmConfig().damping
    recorded = LoadedPolicy(Actor(), {"condition": "mid-air", "arm": {"damping": [2.0] * 7}}, tmp_path)
    assert recorded.arm().damping == (2.0,) * 7 and recorded.arm().armature == ArmConfig().armature
    lagged = LoadedPolicy(Actor(), {"condition": "mid-air", "arm": {"activation_tau_s": 0.03}}, tmp_path)
    assert lagged.arm().activation_tau_s == 0.03 and recorded.arm().activation_tau_s == 0.0
