import os
import subprocess
import sys
from pathlib import Path

import pytest

import vkbd  # noqa: F401  (before any test module imports mujoco: picks the headless EGL backend)

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
LAYOUTS = sorted((ROOT / "layouts").glob("*.json"))


def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true", default=False, help="run tests marked slow")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--runslow"):
        return
    skip = pytest.mark.skip(reason="slow: run with --runslow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


@pytest.fixture
def shared() -> Path:
    if not SHARED.is_dir():
        pytest.skip("../shared is absent")
    return SHARED


@pytest.fixture(scope="session")
def decoder_cache(tmp_path_factory) -> Path:
    """One cache directory (built-in language models, compiled lexicons) for the decoder and tuner
    tests of a run: the default models take ~20 s to build."""
    return tmp_path_factory.mktemp("vkbd-cache")


def run_cli(*args, cwd=None, timeout=300):
    """Run `python -m vkbd ARGS` as a user would; returns the CompletedProcess."""
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    return subprocess.run([sys.executable, "-m", "vkbd", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd or ROOT, env=env, timeout=timeout)


def run_cli_in_process(capsys, monkeypatch, *args):
    """`vkbd ARGS` through the real entry point (`vkbd.cli:main`: same error handling and exit codes) in
    this process, without an interpreter start-up; returns a CompletedProcess like `run_cli`."""
    from vkbd.cli import main

    monkeypatch.setattr(sys, "argv", ["vkbd", *map(str, args)])
    capsys.readouterr()
    try:
        main()
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    out = capsys.readouterr()
    return subprocess.CompletedProcess(["vkbd", *map(str, args)], code, out.out, out.err)


def assert_user_error(proc, *fragments):
    """Exit code 2, no traceback, every fragment in stderr."""
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr + proc.stdout
    for f in fragments:
        assert f in proc.stderr, (f, proc.stderr)


def shipped_training(condition: str):
    """The training configuration the shipped policy of `condition` records (`policies/<condition>`): the
    set-up the tests' untrained policies are built with, so they follow whatever ships."""
    import json

    from vkbd.paths import shipped_policy_dir
    from vkbd.train.config import TrainConfig

    meta = json.loads((shipped_policy_dir(condition) / "metadata.json").read_text())
    return TrainConfig.model_validate(meta["config"])


def export_untrained_policy(directory: Path, condition: str = "mid-air") -> Path:
    """An untrained actor exported exactly as `vkbd train` exports a shipped policy: observation v2, the
    default (second-order) arm record, the shipped policy's recorded training configuration (networks,
    noise, keyboard, target size), the metadata writer of vkbd.train."""
    import torch

    from vkbd.layout import default_layout
    from vkbd.policy.actor import Actor
    from vkbd.policy.io import save_policy
    from vkbd.train.metadata import policy_metadata

    torch.manual_seed(0)
    cfg = shipped_training(condition)
    task = cfg.task(2)
    stages = {"1": {"steps": 0, "tolerance_m": 0.0125, "success_rate": 0.0, "converged": False, "wall_s": 0.0},
              "2": {"steps": 0, "tolerance_m": 0.0, "success_rate": 0.0, "wall_s": 0.0}}
    meta = policy_metadata(config=cfg.model_dump(mode="json"), condition=condition, layout_name=default_layout().name,
                           press=default_layout().press.model_dump(mode="json"),
                           arm=cfg.arm, task=task, hidden=cfg.hidden, stages=stages, wall_s=0.0, seed=cfg.seed,
                           ent_coef=cfg.ent_coef_init)
    actor = Actor(meta["obs_dim"], meta["act_dim"], tuple(meta["hidden"]))
    return save_policy(directory, actor.state_dict(), meta)


@pytest.fixture(scope="session")
def random_policy(tmp_path_factory):
    """An untrained mid-air policy of the kind that ships (see `export_untrained_policy`): exercises loading
    and simulation mechanics on the shipped set-up, not quality."""
    return export_untrained_policy(tmp_path_factory.mktemp("policy") / "random-mid-air")


class CliResult:
    def __init__(self, returncode, stdout, stderr):
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


def invoke(*args, cwd=None):
    """Run `vkbd ARGS` in this process (Typer's CliRunner on `vkbd.cli.app`): the same one-line errors
    and exit codes as the console script, without a 2 s interpreter start per check."""
    from typer.testing import CliRunner

    from vkbd.cli import app

    old = os.getcwd()
    try:
        if cwd is not None:
            os.chdir(cwd)
        r = CliRunner().invoke(app, [str(a) for a in args])
    finally:
        os.chdir(old)
    if r.exception is not None and not isinstance(r.exception, SystemExit):
        raise r.exception
    return CliResult(r.exit_code, r.stdout, r.stderr)


def hex_qwerty_keymap(pitch_m: float = 0.0254):
    """A QWERTY honeycomb like the default layout, for tests that must not depend on layout files."""
    import numpy as np

    from vkbd.decode.keymap import SPACE, KeyMap

    rows = [("qwertyuiop", 0.022, -0.5), ("asdfghjkl'", 0.0, 0.0), ("zxcvbnm.?!", -0.022, 0.5)]
    labels, centers = [], []
    for chars, y, stagger in rows:
        for i, c in enumerate(chars):
            labels.append(c)
            centers.append(((i - 4.5 + stagger) * pitch_m, y))
    labels.append(SPACE)
    centers.append((0.0127, -0.0475))
    return KeyMap(labels=labels, centers_m=np.array(centers), boxes={SPACE: (0.0635, 0.009)}, name="hex-qwerty-test")
