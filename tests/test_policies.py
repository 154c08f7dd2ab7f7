"""The shipped policies: they load (sha256, condition), carry their metadata, and type."""

import json
import shutil

import pytest

from conftest import ROOT
from vkbd.errors import VkbdError
from vkbd.layout import default_layout
from vkbd.paths import DEFAULT_LAYOUT_NAME, shipped_policy_dir
from vkbd.policy.io import load_policy
from vkbd.simulate.engine import SimConfig, simulate

CONDITIONS = ["mid-air", "surface"]


@pytest.mark.parametrize("condition", CONDITIONS)
def test_shipped_policy_metadata(condition):
    directory = shipped_policy_dir(condition)
    assert directory == ROOT / "policies" / condition
    pol = load_policy(directory, condition)
    meta = pol.metadata
    assert meta["condition"] == condition and meta["layout"] == DEFAULT_LAYOUT_NAME  # trained on the default keyboard
    assert meta["press"] == default_layout().press.model_dump(mode="json")
    assert meta["task"].get("target_size") == "zone"  # shown the zone its press must land in
    for stage in ("1", "2"):
        done = meta["stages"][stage]
        assert done["steps"] > 0 and 0 <= done["success_rate"] <= 1 and done["tolerance_m"] >= 0
    assert {"signal_sd", "constant_sd"} <= set(meta["noise"]) and isinstance(meta["seed"], int)
    assert {"vkbd", "mujoco", "stable-baselines3", "torch"} <= set(meta["versions"])
    assert (directory / "actor.safetensors").stat().st_size < 5_000_000


@pytest.mark.parametrize("condition", CONDITIONS)
def test_shipped_policies_are_the_output_of_one_training_command(condition):
    directory = shipped_policy_dir(condition)
    pol = load_policy(directory, condition)
    meta = pol.metadata
    from vkbd.model.arm import ArmConfig

    assert pol.arm() == ArmConfig() and pol.arm().motor.actuator == "second-order"
    assert pol.obs_layout == "v2" and meta["format"] == "vkbd-policy/2" and len(meta["behaviour_sha256"]) == 64
    assert meta["config"]["init_from"] is None  # trained from nothing
    assert meta["command"][:2] == ["vkbd", "train"]
    assert meta["config"]["condition"] == condition and meta["machine"]["cpu_count"] >= 1
    for stage in ("1", "2"):
        assert meta["stages"][stage]["steps"] > 0 and meta["stages"][stage]["wall_s"] > 0
    assert meta["stages"]["2"]["tolerance_m"] == 0.0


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


def test_the_test_policy_is_exported_like_the_shipped_ones(random_policy):
    """The untrained policy the simulate, sweep and CLI tests use has the shipped policies' set-up."""
    from vkbd.env.noise import MotorNoise
    from vkbd.policy.io import BEHAVIOUR_FIELDS

    test, shipped = load_policy(random_policy), load_policy(shipped_policy_dir("mid-air"))
    assert set(test.metadata) == set(shipped.metadata) - {"parent_command", "snapshot"}  # those two: optional
    assert test.metadata["press"] == shipped.metadata["press"] == default_layout().press.model_dump(mode="json")
    for field in BEHAVIOUR_FIELDS:
        assert test.metadata[field] == shipped.metadata[field], field
    assert test.arm().motor.actuator == "second-order" and test.obs_layout == "v2"
    assert MotorNoise(**test.metadata["noise"]).interval_s == 0.02  # the sources' interval (docs/arm-model.md)


@pytest.fixture(scope="module")
def legacy_policy(tmp_path_factory):
    """An untrained policy as the first vkbd wrote them (format 1: observation v1 of 24 values, no arm
    record, so the old joint damping and the paper's instant motors): only for tests of loading old policies."""
    import torch

    from vkbd.policy.actor import Actor
    from vkbd.policy.io import save_policy

    torch.manual_seed(0)
    out = tmp_path_factory.mktemp("policy") / "legacy-mid-air"
    meta = {"format": "vkbd-policy/1", "condition": "mid-air", "layout": "dudley2019-hex", "obs_dim": 24,
            "act_dim": 7, "hidden": [256, 256], "stages": {"2": {"tolerance_m": 0.0}},
            "noise": {"signal_sd": 0.1, "constant_sd": 0.02}, "control_dt_s": 0.02}
    save_policy(out, Actor(24).state_dict(), meta)
    return out


def test_an_old_policy_loads_and_types_with_the_set_up_it_was_trained_on(legacy_policy):
    """A format-1 policy (observation v1, no arm record) still simulates: the old damping, instant motors."""
    from vkbd.model.arm import INSTANT, LEGACY_DAMPING

    pol = load_policy(legacy_policy, "mid-air")
    assert pol.obs_layout == "v1" and pol.arm().damping == LEGACY_DAMPING and pol.arm().motor == INSTANT
    touches, table = simulate(default_layout(), ["ab"], legacy_policy, SimConfig(condition="mid-air", workers=1))
    assert len(table) == 1 and set(touches["hand"]) <= {"left", "right"}


def test_policy_remembers_the_arm_it_was_trained_with(tmp_path):
    from vkbd.model.arm import INSTANT, LEGACY_CONTACT_TIMECONST_S, LEGACY_DAMPING, ArmConfig
    from vkbd.policy.actor import Actor
    from vkbd.policy.io import LoadedPolicy

    legacy = LoadedPolicy(Actor(24), {"condition": "mid-air"}, tmp_path)
    assert legacy.arm().damping == LEGACY_DAMPING != ArmConfig().damping
    assert legacy.arm().motor == INSTANT and legacy.obs_layout == "v1"  # no motor field: the paper's motors
    recorded = LoadedPolicy(Actor(), {"condition": "mid-air", "arm": {"damping": [2.0] * 7}}, tmp_path)
    assert recorded.arm().damping == (2.0,) * 7 and recorded.arm().armature == ArmConfig().armature
    assert recorded.arm().motor == INSTANT
    # no contact time constant: on the surface MuJoCo's default, which every policy before the field was
    # trained with; mid-air keys do not use it, so the arm is today's
    assert recorded.arm().contact_timeconst_s == ArmConfig().contact_timeconst_s
    surface = LoadedPolicy(Actor(), {"condition": "surface", "arm": {"damping": [2.0] * 7}}, tmp_path)
    assert surface.arm().contact_timeconst_s == LEGACY_CONTACT_TIMECONST_S != ArmConfig().contact_timeconst_s
    new = LoadedPolicy(Actor(41), {"condition": "mid-air", "obs_layout": "v2",
                                   "arm": ArmConfig().model_dump(mode="json")}, tmp_path)
    assert new.arm() == ArmConfig() and new.arm().motor.actuator == "second-order"
    lagged = LoadedPolicy(Actor(), {"condition": "mid-air", "arm": {"activation_tau_s": 0.03}}, tmp_path)
    with pytest.raises(VkbdError, match="first-order activation lag"):
        lagged.arm()
    bad = LoadedPolicy(Actor(), {"condition": "mid-air", "arm": {"motor": {"actuator": "hydraulic"}}}, tmp_path)
    with pytest.raises(VkbdError, match="field 'arm': motor.actuator"):
        bad.arm()


@pytest.mark.parametrize("actuator", ["instant", "second-order"])
def test_simulation_uses_the_motor_model_the_policy_was_trained_with(tmp_path, monkeypatch, actuator):
    import torch

    from vkbd.env.core import TypingBatch
    from vkbd.model.actuator import MotorModel
    from vkbd.model.arm import ArmConfig
    from vkbd.policy.actor import Actor
    from vkbd.policy.io import save_policy

    torch.manual_seed(0)
    arm = ArmConfig(motor=MotorModel(actuator=actuator))
    save_policy(tmp_path / "p", Actor(41).state_dict(),
                {"condition": "mid-air", "obs_layout": "v2", "obs_dim": 41, "act_dim": 7, "hidden": [256, 256],
                 "arm": arm.model_dump(mode="json"), "noise": {"signal_sd": 0.1, "constant_sd": 0.02},
                 "control_dt_s": 0.02, "stages": {"2": {"tolerance_m": 0.0}}})
    seen = []
    original = TypingBatch.__init__

    def spy(self, *a, **kw):
        original(self, *a, **kw)
        seen.append((self.arm, self.second_order, self.task.obs_layout))

    monkeypatch.setattr(TypingBatch, "__init__", spy)
    simulate(default_layout(), ["ab"], tmp_path / "p", SimConfig(condition="mid-air", workers=1, hands=1))
    assert seen and all(s == (arm, actuator == "second-order", "v2") for s in seen)


def test_the_test_policy_has_the_shape_of_what_ships(random_policy):
    """Simulation, sweep and CLI tests run `random_policy`: it must be today's observation, motors and arm."""
    from vkbd.model.arm import ArmConfig

    test, shipped = load_policy(random_policy, "mid-air"), load_policy(shipped_policy_dir("mid-air"), "mid-air")
    assert test.obs_layout == shipped.obs_layout == "v2" and test.metadata["obs_dim"] == shipped.metadata["obs_dim"]
    assert test.arm() == shipped.arm() == ArmConfig() and test.metadata["hidden"] == shipped.metadata["hidden"]
    # and it types the same task: noise with its interval, press rule, rewards, control period
    for field in ("noise", "press", "task", "control_dt_s"):
        assert test.metadata[field] == shipped.metadata[field], field


def test_a_policy_records_no_path_of_the_machine_it_trained_on(random_policy):
    """Policies are shared data: their metadata names the built-in keyboard, not where it lay on disk."""
    from pathlib import PurePath

    def strings(value):
        if isinstance(value, dict):
            for v in value.values():
                yield from strings(v)
        elif isinstance(value, list):
            for v in value:
                yield from strings(v)
        elif isinstance(value, str):
            yield value

    meta = load_policy(random_policy).metadata
    assert meta["layout"] == DEFAULT_LAYOUT_NAME and meta["config"]["layout"] == "layouts/dudley2019-hex-fingertip.json"
    assert not [s for s in strings(meta) if PurePath(s).is_absolute()]


def _without_outputs(argv: list[str]) -> list[str]:
    """A `vkbd train` command line without where it wrote (--out, --export) and without --force."""
    out, skip = [], False
    for a in argv:
        if skip:
            skip = False
        elif a in ("--out", "--export"):
            skip = True
        elif a != "--force":
            out.append(a)
    return out


@pytest.mark.parametrize("condition", CONDITIONS)
def test_make_policies_runs_the_commands_the_shipped_policies_record(condition):
    """`make policies` reproduces what ships: its command for each condition is the one in the policy's
    metadata, up to where the files go."""
    import shlex

    makefile = (ROOT / "Makefile").read_text()
    variables = dict(line.split(" := ", 1) for line in makefile.splitlines() if " := " in line)
    target = makefile.split("\npolicies:", 1)[1].split("\n\n", 1)[0]
    commands = [shlex.split(part.split("&")[0].replace("$(VENV)/bin/vkbd", "vkbd"))
                for part in target.split("\n") if "vkbd train" in part]
    commands = [[w for word in cmd for w in (variables[word[2:-1]].split() if word.startswith("$(") else [word])]
                for cmd in commands]
    ours = [c for c in commands if c[c.index("--condition") + 1] == condition]
    meta = load_policy(shipped_policy_dir(condition), condition).metadata
    recorded = _without_outputs(meta["command"])
    assert len(ours) == 1 and _without_outputs(ours[0]) == recorded


def test_the_tests_untrained_policy_is_set_up_as_the_shipped_one(random_policy):
    """Simulation, sweep and CLI tests run `random_policy`: it must record the shipped policy's observation,
    arm, task and training options, so they exercise the model that ships."""
    import json

    from vkbd.paths import shipped_policy_dir
    from vkbd.train.config import TrainConfig

    shipped = json.loads((shipped_policy_dir("mid-air") / "metadata.json").read_text())
    ours = json.loads((random_policy / "metadata.json").read_text())
    for key in ("obs_dim", "act_dim", "hidden", "arm", "task"):
        assert ours[key] == shipped[key], key
    # options added since the shipped run are recorded at their defaults, which it trained with
    assert TrainConfig.model_validate(ours["config"]) == TrainConfig.model_validate(shipped["config"])
