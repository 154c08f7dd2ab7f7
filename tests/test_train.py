"""Training: the loop, checkpoints and exact resume, the run lock, option checks, metadata. Not quality."""

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from conftest import ROOT, run_cli
from vkbd.env.curriculum import Curriculum, stage1_curriculum
from vkbd.errors import VkbdError
from vkbd.layout.io import default_layout
from vkbd.policy.io import load_policy
from vkbd.train import sac
from vkbd.train.checkpoint import RunLock, checkpoint_dir, read_state
from vkbd.train.cli import merge_resume
from vkbd.train.config import TrainConfig
from vkbd.train.sac import Run
from vkbd.train.state import RunState, Snapshot, StageResult


def small_config(tmp_path, name="run", **kw):
    return TrainConfig(out=str(tmp_path / name), steps={1: 1600, 2: 800}, n_envs=4, gradient_steps=1,
                       learning_starts=400, buffer_size=4000, batch_size=64, log_every_steps=400,
                       checkpoint_every_s=1e9, snapshot_window=5, **kw)


def cli(*args):
    """`vkbd ARGS` in-process: (exit code, stdout + the one-line error a user would see)."""
    from vkbd.cli import app

    result = CliRunner().invoke(app, [str(a) for a in args])
    if isinstance(result.exception, VkbdError):
        return 2, result.output + f"vkbd: error: {result.exception}"
    return result.exit_code, result.output


def _interrupted_run(tmp_path, monkeypatch, at=1000, **kw):
    cfg = small_config(tmp_path, **kw)
    original = sac.StageCallback._on_step

    def interrupt(self):
        if self.run.stage == 1 and self.run.stage_steps() >= at:
            raise KeyboardInterrupt  # what Ctrl-C (or SIGTERM) does mid-run
        return original(self)

    monkeypatch.setattr(sac.StageCallback, "_on_step", interrupt)
    with pytest.raises(KeyboardInterrupt):
        Run(cfg, resume=False).execute()
    monkeypatch.setattr(sac.StageCallback, "_on_step", original)
    return cfg


def test_interrupt_saves_a_checkpoint_and_resume_continues_exactly(tmp_path, monkeypatch):
    cfg = _interrupted_run(tmp_path, monkeypatch)
    ckpt = checkpoint_dir(tmp_path / "run")
    state = json.loads((ckpt / "state.json").read_text())
    assert state["stage_index"] == 0 and 1000 <= state["num_timesteps"] < 1600
    with np.load(ckpt / "replay.npz") as z:
        saved_pos = int(z["pos"])
    # the buffer holds every transition so far except the in-flight one (SB3 calls back before storing it)
    assert saved_pos * cfg.n_envs == state["num_timesteps"] - cfg.n_envs
    run = Run(cfg, resume=True)
    chosen = run.execute()
    assert run.state.stage_done["1"].steps == 1600 and run.state.stage_done["2"].steps == 800
    assert run.model.num_timesteps == 2400 and chosen.name in ("policy", "best-policy")
    log = (tmp_path / "run" / "log.csv").read_text().splitlines()
    assert log[0].startswith("wall_s,step,stage") and len(log) > 3
    # --resume --steps N on a finished run continues its last stage up to N steps
    longer = cfg.model_copy(update={"steps": {1: 1600, 2: 1200}})
    run = Run(longer, resume=True)
    run.execute()
    assert run.state.stage_done["2"].steps == 1200 and run.state.stage_done["1"].steps == 1600
    # --resume of a run with nothing left to train: one line, exit 2, before any work (no traceback)
    code, out = cli("train", "--resume", "--out", tmp_path / "run")
    assert code == 2 and "has finished training (stage 2: 1200 steps)" in out and "--steps N above 1200" in out, out


def test_exported_metadata_records_what_reproduces_the_policy(tmp_path):
    cfg = small_config(tmp_path, seed=3)
    Run(cfg, resume=False).execute()
    pol = load_policy(tmp_path / "run" / "policy", "mid-air")
    meta = pol.metadata
    assert meta["format"] == "vkbd-policy/2" and meta["obs_layout"] == "v2" and meta["obs_dim"] == 41
    assert meta["config"] == cfg.model_dump(mode="json") and meta["seed"] == 3
    assert meta["arm"]["motor"]["actuator"] == "second-order" and pol.arm() == cfg.arm
    assert meta["noise"] == cfg.noise_model().model_dump() == {"signal_sd": 0.103, "constant_sd": 0.185, "interval_s": 0.002}
    assert meta["machine"]["cpu_count"] >= 1 and isinstance(meta["command"], list)
    assert set(meta["versions"]) >= {"vkbd", "mujoco", "stable-baselines3", "torch", "python"}
    for s in ("1", "2"):
        assert meta["stages"][s]["steps"] > 0 and meta["stages"][s]["wall_s"] >= 0
    assert meta["wall_s"] >= meta["stages"]["1"]["wall_s"]
    assert len(meta["sha256"]) == 64 and len(meta["behaviour_sha256"]) == 64


@pytest.mark.parametrize("edit", [
    lambda m: m["arm"].update(damping=[8.0] * 7),
    lambda m: m["arm"]["motor"].update(actuator="instant"),
    lambda m: m["noise"].update(constant_sd=0.0),
    lambda m: m.update(control_dt_s=0.01),
    lambda m: m.update(obs_layout="v1"),
])
def test_editing_behaviour_fields_of_a_policy_is_refused(tmp_path, random_policy, edit):
    src = tmp_path / "p"
    shutil.copytree(random_policy, src)
    meta = json.loads((src / "metadata.json").read_text())
    load_policy(src)  # as exported: loads
    edit(meta)
    (src / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(VkbdError, match="edited after training"):
        load_policy(src)


def test_a_run_configured_before_the_contact_time_constant_resumes_as_it_was_configured():
    from vkbd.model.arm import LEGACY_CONTACT_TIMECONST_S, ArmConfig
    from vkbd.paths import layouts_dir
    from vkbd.train.cli import recorded_set_up

    today = TrainConfig(condition="surface").model_dump(mode="json")
    assert recorded_set_up(today) == today
    before = dict(today, arm={k: v for k, v in today["arm"].items() if k != "contact_timeconst_s"})
    old = TrainConfig(**recorded_set_up(before))
    assert old.arm.contact_timeconst_s == LEGACY_CONTACT_TIMECONST_S != ArmConfig().contact_timeconst_s
    assert Path(old.layout) == layouts_dir() / "dudley2019-hex.json"  # the default keyboard of its day
    given = TrainConfig(**recorded_set_up(dict(before, layout="my.json")))
    assert given.layout == "my.json"


def test_resume_merge_keeps_the_runs_config_and_refuses_contradictions():
    saved = TrainConfig(condition="surface", steps={1: 15_000, 2: 15_000}).model_dump(mode="json")
    assert merge_resume(saved, {"condition": None, "seed": None}) == saved
    assert merge_resume(saved, {"condition": "surface"})["condition"] == "surface"
    assert merge_resume(saved, {"steps": {1: 20_000, 2: 20_000}})["steps"] == {"1": 20_000, "2": 20_000}
    with pytest.raises(VkbdError, match="--condition 'mid-air' contradicts the run's own setting 'surface'"):
        merge_resume(saved, {"condition": "mid-air"})
    with pytest.raises(VkbdError, match="--learning-rate"):
        merge_resume(saved, {"learning_rate": 1e-3})
    with pytest.raises(VkbdError, match="--ent-coef 0.2 contradicts"):  # the option, not the field's name
        merge_resume(saved, {"ent_coef_init": 0.2})


def test_a_state_json_loads_and_is_written_back_as_it_was():
    """Checkpoints on disk resume: their state.json round-trips key for key, keys not yet set stay absent
    and keys this version does not know are kept."""
    saved = {"stage_index": 1, "stage_start": 3200,
             "stage_done": {"1": {"steps": 1600, "tolerance_m": 0.3, "success_rate": 0.91, "converged": False,
                                  "wall_s": 4.7, "run": "runs/a"},
                            "2": {"steps": 800, "tolerance_m": 0.1, "success_rate": 0.375}},
             "wall_s": 14.2, "curriculum": {"2": {"tolerance": 0.1, "last_change": 0, "outcomes": [True, False]}},
             "config": TrainConfig(stages=[2], init_from="runs/a").model_dump(mode="json"), "init_from": "runs/a",
             "stage_wall_start": 11.7, "best": {"score": [-0.1, 0.375], "steps": 800, "tolerance_m": 0.1,
                                                 "success_rate": 0.375, "wall_s": 14.2},
             "num_timesteps": 3200, "n_updates": 199, "note": "a key of another version"}
    state = RunState.model_validate(json.loads(json.dumps(saved)))
    assert state.to_json() == saved and list(state.to_json()) == list(saved)
    assert state.stage_done["1"].run == "runs/a" and state.best.steps == 800 and state.stage(TrainConfig()) == 2
    assert list(RunState.fresh(TrainConfig()).to_json()) == ["stage_index", "stage_start", "stage_done", "wall_s",
                                                              "curriculum", "config", "stage_wall_start"]


def test_one_order_ranks_the_snapshots_and_the_final_policy():
    best = Snapshot.take(steps=500, tolerance_m=0.0, success_rate=0.9, wall_s=1.04)
    assert best.score == [0.0, 0.9] and best.wall_s == 1.0
    assert best.beats(StageResult(steps=800, tolerance_m=0.001, success_rate=1.0))  # the tolerance first
    assert not best.beats(StageResult(steps=800, tolerance_m=0.0, success_rate=0.9 + 1e-9))  # a tie: not better
    assert Snapshot.take(600, 0.0, 0.95, 2.0).beats(best) and not best.beats(best)
    # policies that both took the typing test compare by it at equal tolerance, whatever the window said
    tested = Snapshot.take(700, 0.0, 0.5, 3.0, typing_accuracy=0.8)
    assert tested.beats(Snapshot.take(650, 0.0, 0.99, 2.5, typing_accuracy=0.7))
    assert not tested.beats(StageResult(steps=800, tolerance_m=0.0, success_rate=0.1), 0.81)  # the final policy's
    assert tested.beats(StageResult(steps=800, tolerance_m=0.0, success_rate=0.1))  # untested: the window
    assert not tested.beats(StageResult(steps=800, tolerance_m=0.0, success_rate=0.9))


def test_the_typing_test_scores_a_policy_and_leaves_the_generators_as_it_found_them(random_policy):
    import random

    import torch

    from vkbd.layout import default_layout
    from vkbd.train.evaluation import evaluation_phrases, typing_accuracy

    layout = default_layout()
    torch.manual_seed(3), np.random.seed(3), random.seed(3)
    before = torch.get_rng_state(), np.random.get_state()[1].copy(), random.getstate()
    accuracy = typing_accuracy(random_policy, layout, evaluation_phrases(layout, 1))
    assert 0.0 <= accuracy <= 1.0
    assert torch.equal(torch.get_rng_state(), before[0]) and np.array_equal(np.random.get_state()[1], before[1])
    assert random.getstate() == before[2]
    assert evaluation_phrases(layout, 30)[0] == "the river runs under the old bridge"


def test_at_the_floor_the_typing_test_picks_the_snapshot_and_leaves_training_as_it_was(tmp_path, monkeypatch):
    """With --snapshot-eval, snapshots at the curriculum's floor are kept by their typing test (here
    scripted) and the final policy takes it too; the weights trained are those of a run without it."""
    monkeypatch.setattr(Curriculum, "at_floor", property(lambda self: True))
    longer = {"steps": {1: 1600, 2: 2000}}
    plain = Run(small_config(tmp_path, "plain", stages=[2]).model_copy(update=longer), resume=False)
    plain_dir = plain.execute()
    scores = iter([0.5, 0.9, 0.3, 0.2, 0.1, 0.1, 0.1, 0.1])
    tested = Run(small_config(tmp_path, "tested", stages=[2], snapshot_eval_phrases=1,
                              snapshot_eval_every_steps=400).model_copy(update=longer), resume=False)
    monkeypatch.setattr(tested, "typing_test", lambda policy_dir: next(scores))
    shipped = tested.execute()
    final_plain = load_policy(tmp_path / "plain" / "policy")
    final_tested = load_policy(tmp_path / "tested" / "policy")
    assert final_plain.metadata["sha256"] == final_tested.metadata["sha256"]  # training unchanged
    best = load_policy(shipped).metadata["snapshot"]
    assert shipped.name == "best-policy" and best["typing_accuracy"] == 0.9
    assert tested.state.best.typing_accuracy == 0.9 and not (tmp_path / "tested" / "candidate-policy").exists()
    assert "typing test: accuracy 90.0 %" in (tmp_path / "tested" / "events.log").read_text().replace("90.0%", "90.0 %")
    assert plain_dir.name in ("policy", "best-policy")


def test_the_last_stage_stops_once_its_kept_snapshot_is_perfect(tmp_path, monkeypatch):
    """A typing test of 100 % at the floor cannot be beaten (`Snapshot.beats` is strict), so the stage
    ends there and ships that snapshot; without the stop the run trains its steps and ships the same."""
    monkeypatch.setattr(Curriculum, "at_floor", property(lambda self: True))
    longer = {"steps": {1: 1600, 2: 2400}}
    runs = {}
    for name, stop in (("stops", True), ("trains-on", False)):
        scores = iter([0.5, 1.0] + [0.9] * 20)
        run = Run(small_config(tmp_path, name, stages=[2], snapshot_eval_phrases=1, snapshot_eval_every_steps=400,
                               stop_at_perfect_snapshot=stop).model_copy(update=longer), resume=False)
        monkeypatch.setattr(run, "typing_test", lambda policy_dir, s=scores: next(s))
        runs[name] = (run, run.execute())
    (stops, shipped), (trains_on, shipped_late) = runs["stops"], runs["trains-on"]
    assert stops.state.stage_done["2"].steps < 2400 <= trains_on.state.stage_done["2"].steps
    assert "stopped: the kept snapshot scored 100 %" in (tmp_path / "stops" / "events.log").read_text()
    assert shipped.name == shipped_late.name == "best-policy"
    first, late = load_policy(shipped).metadata, load_policy(shipped_late).metadata
    assert first["snapshot"]["typing_accuracy"] == 1.0 and first["sha256"] == late["sha256"]


def test_the_help_states_the_defaults_of_trainconfig(monkeypatch):
    """A default changed in TrainConfig is the default `vkbd train --help` states."""
    import click
    import typer

    import vkbd.train.config as config
    from vkbd.cli import app

    class Changed(config.TrainConfig):
        n_envs: int = 7
        learning_rate: float = 1e-3
        hidden: tuple[int, int] = (64, 32)

    monkeypatch.setattr(config, "TrainConfig", Changed)
    command = typer.main.get_command(app).commands["train"]
    ctx = click.Context(command, info_name="train")
    command.format_help(ctx, ctx.make_formatter())
    helps = {p.opts[0]: p.help for p in command.params}
    assert "(default 7)" in helps["--n-envs"] and "(default 0.001)" in helps["--learning-rate"]
    assert "(default 64,32)" in helps["--hidden"] and "in (0, 1) (default 0.99)" in helps["--gamma"]
    assert "default: 400k stage 1" in helps["--steps"] and "{" not in "".join(h or "" for h in helps.values())


def test_resume_without_flags_continues_the_run_as_configured(tmp_path, monkeypatch):
    cfg = _interrupted_run(tmp_path, monkeypatch, condition="surface")
    seen = {}
    monkeypatch.setattr("vkbd.train.cli._run", lambda c, resume: (seen.update(cfg=c, resume=resume),
                                                                  (RunState.fresh(c), tmp_path))[1])
    code, out = cli("train", "--resume", "--out", tmp_path / "run")
    assert code == 0, out
    assert seen["resume"] and seen["cfg"].condition == "surface" and seen["cfg"].steps == cfg.steps
    assert seen["cfg"].n_envs == 4 and seen["cfg"].learning_starts == 400  # not the CLI defaults
    code, out = cli("train", "--resume", "--out", tmp_path / "run", "--condition", "mid-air")
    assert code == 2 and "contradicts" in out
    assert json.loads((tmp_path / "run" / "config.json").read_text())["condition"] == "surface"


def test_a_new_run_refuses_a_directory_that_holds_one(tmp_path, monkeypatch):
    _interrupted_run(tmp_path, monkeypatch)
    code, out = cli("train", "--out", tmp_path / "run")
    assert code == 2 and "already holds a training run" in out


def test_a_run_directory_is_locked_while_a_trainer_uses_it(tmp_path):
    with RunLock(tmp_path / "busy"):
        code, out = cli("train", "--out", tmp_path / "busy", "--steps", "100")
        assert code == 2 and "in use by a running 'vkbd train'" in out
        with pytest.raises(VkbdError, match="in use"):
            RunLock(tmp_path / "busy").__enter__()
    with RunLock(tmp_path / "busy"):  # released when the holder is done
        pass


@pytest.mark.parametrize("where", ["between the renames", "while writing the new one"])
def test_a_kill_during_a_checkpoint_swap_leaves_a_resumable_run(tmp_path, monkeypatch, where):
    cfg = _interrupted_run(tmp_path, monkeypatch)
    run_dir = tmp_path / "run"
    before = read_state(run_dir)["num_timesteps"]
    if where == "between the renames":  # the old checkpoint moved aside, the new one not yet in place
        (run_dir / "checkpoint").rename(run_dir / "checkpoint.old")
        shutil.copytree(run_dir / "checkpoint.old", run_dir / "checkpoint.tmp")
    else:  # a half-written new checkpoint (no COMPLETE marker) beside the last good one
        (run_dir / "checkpoint.tmp").mkdir()
        (run_dir / "checkpoint.tmp" / "nets.pt").write_bytes(b"partial")
    assert read_state(run_dir)["num_timesteps"] == before
    assert not (run_dir / "checkpoint.tmp").exists() and not (run_dir / "checkpoint.old").exists()
    run = Run(cfg, resume=True)
    run.execute()
    assert run.state.stage_done["2"].steps == 800


def test_spread_resets_only_in_the_stages_named():
    from vkbd.train.config import TrainConfig

    both = TrainConfig(reset_spread=0.5)
    first = TrainConfig(reset_spread=0.5, reset_spread_stages=[1])
    assert [both.task(s).reset_spread for s in (1, 2)] == [0.5, 0.5]
    assert [first.task(s).reset_spread for s in (1, 2)] == [0.5, 0.0]


def test_a_held_start_reaches_the_task_and_is_recorded_only_when_held():
    from vkbd.train.metadata import policy_metadata

    assert TrainConfig().task(2).start_motor == "rest"  # what the shipped policies trained with
    for stage in (1, 2):
        assert TrainConfig(start_motor="hold").task(stage).start_motor == "hold"
    held_late = TrainConfig(start_motor="hold", start_motor_stages=[2])
    assert held_late.task(1).start_motor == "rest" and held_late.task(2).start_motor == "hold"
    records = {}
    for start in ("rest", "hold"):
        cfg = TrainConfig(start_motor=start)
        records[start] = policy_metadata(config={}, condition="mid-air", layout_name="x", press={}, arm=cfg.arm,
                                         task=cfg.task(2), hidden=[8], stages={}, wall_s=0.0, seed=0,
                                         ent_coef=0.1)["task"]
    assert "start_motor" not in records["rest"]  # a record without it means rest, as every earlier policy
    assert records["hold"]["start_motor"] == "hold"


def test_a_sensory_delay_reaches_both_stages_and_simulation_and_is_recorded_only_when_set():
    from vkbd.simulate.engine import policy_task
    from vkbd.train.metadata import policy_metadata

    assert TrainConfig().task(2).sensory_delay_s == (0.0, 0.0)  # the paper's agent, the shipped policies
    cfg = TrainConfig(sensory_delay_s=(0.05, 0.1))
    assert cfg.task(1).sensory_delay_s == cfg.task(2).sensory_delay_s == (0.05, 0.1)
    records = {name: policy_metadata(config={}, condition="mid-air", layout_name="x", press={}, arm=c.arm,
                                     task=c.task(2), hidden=[8], stages={}, wall_s=0.0, seed=0, ent_coef=0.1)
               for name, c in (("none", TrainConfig()), ("delayed", cfg))}
    assert "sensory_delay_s" not in records["none"]["task"]
    assert records["delayed"]["task"]["sensory_delay_s"] == [0.05, 0.1]

    class Recorded:  # what simulation reads of a loaded policy
        metadata, obs_layout = records["delayed"], "v2"

        @staticmethod
        def arm():
            return cfg.arm

    assert policy_task(Recorded).sensory_delay_s == (0.05, 0.1)


def test_efference_copies_reach_both_stages_the_metadata_and_simulation():
    from vkbd.simulate.engine import policy_task
    from vkbd.train.metadata import policy_metadata

    cfg = TrainConfig(sensory_delay_s=(0.06, 0.1), efference_steps=5)
    assert cfg.task(1).efference_steps == cfg.task(2).efference_steps == 5
    meta = policy_metadata(config={}, condition="mid-air", layout_name="x", press={}, arm=cfg.arm, task=cfg.task(2),
                           hidden=[8], stages={}, wall_s=0.0, seed=0, ent_coef=0.1)
    assert meta["obs_dim"] == 41 + 35 and meta["task"]["efference_steps"] == 5
    plain = policy_metadata(config={}, condition="mid-air", layout_name="x", press={}, arm=cfg.arm,
                            task=TrainConfig().task(2), hidden=[8], stages={}, wall_s=0.0, seed=0, ent_coef=0.1)
    assert "efference_steps" not in plain["task"] and plain["obs_dim"] == 41

    class Recorded:
        metadata, obs_layout = meta, "v2"

        @staticmethod
        def arm():
            return cfg.arm

    assert policy_task(Recorded).efference_steps == 5


def test_passage_lengths_reach_the_stage_2_stimuli():
    from vkbd.env.typing_env import make_stimuli

    assert TrainConfig().task(2).passage_chars == (20, 100)  # the paper's, the shipped policies'
    task = TrainConfig(passage_chars=(9, 20)).task(2)
    stimuli = make_stimuli(default_layout(), 2, None, task.passage_chars)
    rng = np.random.default_rng(0)
    lengths = [len(stimuli.sample(rng).keys) for _ in range(300)]
    assert 7 <= min(lengths) and max(lengths) <= 20 and np.mean(lengths) < 16


def test_episode_end_reaches_the_task():
    from vkbd.train.config import TrainConfig

    assert TrainConfig().task(2).episode_end == "press"  # the paper's episodes, the shipped surface policy's
    assert TrainConfig(episode_end="phrase").task(2).episode_end == "phrase"


def test_the_critics_bound_is_the_largest_return_of_the_episode():
    from vkbd.train.config import TrainConfig
    from vkbd.train.sac import value_bound

    assert value_bound(TrainConfig().task(2), 0.99) == 10.0  # one press per episode
    assert value_bound(TrainConfig(episode_end="release").task(2), 0.99) == 10.0
    assert value_bound(TrainConfig(episode_end="phrase").task(2), 0.99) == pytest.approx(1000.0)
    assert value_bound(TrainConfig(episode_end="phrase").task(1), 0.99) == 1.0  # stage 1 reaches end episodes


@pytest.mark.parametrize("args, fragment", [
    (("--stage", "3"), "--stage"),
    (("--condition", "water"), "water"),
    (("--motor", "hydraulic"), "--motor"),
    (("--n-envs", "0"), "--n-envs must be positive"),
    (("--threads", "0"), "--threads must be positive"),
    (("--checkpoint-every", "0"), "--checkpoint-every must be positive"),
    (("--gradient-steps", "-1"), "--gradient-steps must be positive"),
    (("--gamma", "5"), "--gamma must lie in (0, 1)"),
    (("--noise-signal", "-1"), "--noise-signal"),
    (("--steps", "0"), "--steps"),
    (("--steps", "1,2,3"), "--steps: expected N or N1,N2"),
    (("--gradient-steps", "2,x"), "--gradient-steps: expected N or N1,N2"),
    (("--gradient-steps", "0"), "--gradient-steps"),
    (("--snapshot-eval", "31"), "--snapshot-eval"),
    (("--stage", "2"), "--init-from"),
    (("--init-from", "nowhere", "--stage", "2"), "no complete training checkpoint"),
    (("--corpus", "nope.txt"), "nope.txt"),
    (("--resume",), "no checkpoint"),
    (("--hidden", "128"), "--hidden"),
    (("--hidden", "a,b"), "--hidden"),
    (("--hidden", "0,128"), "--hidden must be positive"),
    (("--critic-hidden", "256"), "--critic-hidden: expected two positive widths"),
    (("--algorithm", "ppo"), "--algorithm"),
    (("--reset-spread", "1.5"), "--reset-spread"),
    (("--reset-spread-stages", "3"), "--reset-spread-stages"),
    (("--episode-end", "relase"), "--episode-end: input should be 'press', 'release' or 'phrase'"),
    (("--start-motor", "held"), "--start-motor: input should be 'rest' or 'hold'"),
    (("--start-motor-stages", "x"), "--start-motor-stages: expected 1, 2 or 1,2"),
    (("--start-motor-stages", "3"), "--start-motor-stages"),
    (("--passage-chars", "20"), "--passage-chars: expected MIN,MAX"),
    (("--passage-chars", "30,9"), "--passage-chars: expected MIN <= MAX"),
    (("--passage-chars", "0,9"), "--passage-chars"),
    (("--sensory-delay", "0.1"), "--sensory-delay: expected two delays"),
    (("--sensory-delay", "0.05,-1"), "--sensory-delay"),
    (("--noise-interval", "0"), "--noise-interval must be positive"),
    (("--batch-size", "0"), "--batch-size must be positive"),
    (("--critic-warmup", "-1"), "--critic-warmup must be non-negative"),
    (("--condition", "all", "--ent-coef", "0"), "--ent-coef must be positive"),
])
def test_option_errors_are_one_line_and_exit_2(tmp_path, args, fragment):
    code, out = cli("train", "--out", tmp_path / "x", *args)
    assert code == 2 and fragment in out, out
    assert "Traceback" not in out
    assert not (tmp_path / "x").exists()  # a failed run leaves no directory (not even its .lock)


def test_train_past_perfect_keeps_the_last_stage_running(tmp_path, monkeypatch):
    seen = []
    monkeypatch.setattr("vkbd.train.cli._run", lambda c, resume: seen.append(c) or (RunState.fresh(c), tmp_path))
    for name, extra in (("a", []), ("b", ["--train-past-perfect"])):
        code, out = cli("train", "--out", tmp_path / name, "--steps", "100", *extra)
        assert code == 0, out
    assert [c.stop_at_perfect_snapshot for c in seen] == [True, False]


def test_export_never_replaces_a_policy_unless_forced(tmp_path, monkeypatch):
    held = tmp_path / "policies" / "mid-air"
    held.mkdir(parents=True)
    (held / "actor.safetensors").write_bytes(b"the policy that was there")
    code, out = cli("train", "--out", tmp_path / "run", "--steps", "100", "--export", held)
    assert code == 2 and "already holds a policy (actor.safetensors); pass --force" in out, out
    code, out = cli("train", "--condition", "all", "--out", tmp_path / "runs", "--export", tmp_path / "policies")
    assert code == 2 and "already holds a policy" in out, out
    assert (held / "actor.safetensors").read_bytes() == b"the policy that was there"
    assert not (tmp_path / "run").exists() and not (tmp_path / "runs").exists()  # refused before any training
    src = tmp_path / "trained"
    src.mkdir()
    (src / "actor.safetensors").write_bytes(b"new")
    (src / "metadata.json").write_text("{}")
    monkeypatch.setattr("vkbd.train.cli._run", lambda c, resume: (RunState.fresh(c), src))
    code, out = cli("train", "--out", tmp_path / "run", "--steps", "100", "--export", held, "--force")
    assert code == 0, out
    assert (held / "actor.safetensors").read_bytes() == b"new"


def test_a_checkpoint_holds_the_buffers_transitions_not_its_capacity(tmp_path):
    """A short run's replay.npz is as large as what it stored; loading it restores the buffer exactly."""
    import gymnasium as gym
    from stable_baselines3.common.buffers import ReplayBuffer

    from vkbd.train.checkpoint import load_buffer, save_buffer

    obs, act = gym.spaces.Box(-1, 1, (40,), np.float32), gym.spaces.Box(-1, 1, (7,), np.float32)
    rng = np.random.default_rng(0)

    def buffer(filled):
        rb = ReplayBuffer(300_000, obs, act, device="cpu", n_envs=16)
        for _ in range(filled):
            o = rng.random((16, 40), dtype=np.float32)
            rb.add(o, o + 1, rng.random((16, 7), dtype=np.float32), rng.random(16), np.zeros(16), [{}] * 16)
        return rb

    rb = buffer(375)  # 6000 env steps
    save_buffer(rb, tmp_path / "replay.npz")
    assert (tmp_path / "replay.npz").stat().st_size < 3_000_000  # not ~110 MB
    back = ReplayBuffer(300_000, obs, act, device="cpu", n_envs=16)
    load_buffer(back, tmp_path / "replay.npz")
    assert back.pos == rb.pos == 375 and not back.full
    for name in ("observations", "next_observations", "actions", "rewards", "dones"):
        assert np.array_equal(getattr(back, name), getattr(rb, name)), name


def test_stage1_stops_at_convergence():
    cur = Curriculum(stage1_curriculum(0.0125))
    assert not sac.stage1_converged(cur)
    cur.tolerance = 0.0125
    for _ in range(60):
        cur.record(True)
    assert sac.stage1_converged(cur)
    for _ in range(20):
        cur.record(False)
    assert not sac.stage1_converged(cur)  # 60 / 80 = 75 % is below the threshold


def test_stage2_from_the_stage1_checkpoint_of_another_run(tmp_path):
    import torch
    from safetensors.torch import load_file

    Run(small_config(tmp_path, stages=[1]), resume=False).execute()
    cfg = small_config(tmp_path, "run2", stages=[2], init_from=str(tmp_path / "run"), condition="surface")
    run = Run(cfg, resume=False)
    run.execute()
    assert run.state.stage_done["2"].steps == 800 and run.state.init_from == str(tmp_path / "run")
    meta = load_policy(tmp_path / "run2" / "policy", "surface").metadata
    assert meta["stages"]["1"]["run"] == str(tmp_path / "run") and meta["stages"]["1"]["steps"] == 1600
    best = load_policy(tmp_path / "run2" / "best-policy", "surface").metadata  # best-so-far snapshot
    assert best["stages"]["2"]["snapshot"] is True and best["stages"]["2"]["steps"] <= 800
    # its 800 steps lie within the critic warm-up: the critics learned, the actor stayed as stage 1 left it
    assert run.cfg.critic_warmup_steps > 800 and run.model.num_timesteps > 1600 + cfg.learning_starts
    stage1, stage2 = (load_file(str(tmp_path / r / "policy" / "actor.safetensors")) for r in ("run", "run2"))
    assert all(torch.equal(stage1[k], stage2[k]) for k in stage1)


def test_critic_targets_are_bounded_by_the_largest_return(tmp_path):
    import torch

    run = Run(small_config(tmp_path, stages=[2]), resume=False)
    run.build_model(2)
    model = run.model
    assert run.critic_bound.q_max == 10.0
    obs, act = torch.randn(64, 41), torch.rand(64, 7) * 2 - 1
    with torch.no_grad():
        for p in model.critic_target.parameters():
            p.add_(1.0)  # push the target critics' outputs far up
        model.critic.load_state_dict(model.critic_target.state_dict())
        unbounded = model.critic(obs, act)[0]
        bounded = model.critic_target(obs, act)
    assert unbounded.max() > 10.0
    assert all(q.max() <= 10.0 for q in bounded) and torch.equal(bounded[0], unbounded.clamp(max=10.0))


def test_sac_bootstraps_from_the_bounded_target_and_counts_updates_where_sb3_compat_reads_them(tmp_path):
    """The two things vkbd relies on inside SB3's SAC: its update bootstraps through `critic_target`
    (so the bound applies) and it keeps the update count where vkbd.train.sb3_compat reads and writes it."""
    from vkbd.train.sb3_compat import set_update_count, update_count

    run = Run(small_config(tmp_path), resume=False)
    run.build_model(1)
    model = run.model
    calls = []
    model.critic_target.register_forward_hook(lambda *_: calls.append(1))
    model.learn(total_timesteps=600, reset_num_timesteps=False)
    logged = model.logger.name_to_value["train/n_updates"]
    assert update_count(model) == logged == len(calls) > 0  # one bootstrapped target per update
    set_update_count(model, 1000)
    model.learn(total_timesteps=40, reset_num_timesteps=False)
    assert model.logger.name_to_value["train/n_updates"] == 1000 + 40 // 4 == update_count(model)


def test_each_stage_starts_from_a_reset_of_its_own_env(tmp_path, monkeypatch):
    from vkbd.train.vec_env import TypingVecEnv

    resets = []
    original = TypingVecEnv.reset
    monkeypatch.setattr(TypingVecEnv, "reset", lambda self: (resets.append(self.batch.task.stage), original(self))[1])
    cfg = small_config(tmp_path).model_copy(update={"steps": {1: 200, 2: 200}})
    Run(cfg, resume=False).execute()
    assert resets == [1, 2]


def test_each_stage_takes_its_own_number_of_updates_and_a_single_count_means_both(tmp_path, monkeypatch):
    assert TrainConfig(gradient_steps=3).gradient_steps == {1: 3, 2: 3}  # config.json of earlier runs
    seen = []
    original = sac.StageCallback._on_step

    def record(self):
        seen.append((self.run.stage, self.run.model.gradient_steps))
        return original(self)

    monkeypatch.setattr(sac.StageCallback, "_on_step", record)
    cfg = small_config(tmp_path).model_copy(update={"steps": {1: 200, 2: 200}, "gradient_steps": {1: 2, 2: 1}})
    Run(cfg, resume=False).execute()
    assert set(seen) == {(1, 2), (2, 1)}


def test_train_from_nothing_exports_a_policy_that_simulate_loads(tmp_path):
    """The one subprocess smoke test of `vkbd train`: --stage all from nothing, then `vkbd simulate --policy`."""
    proc = run_cli("train", "--condition", "surface", "--steps", "1200", "--n-envs", "4", "--out", tmp_path / "r",
                   "--export", tmp_path / "shipped")
    assert proc.returncode == 0, proc.stderr
    assert "surface stage 2: " in proc.stdout
    meta = json.loads((tmp_path / "shipped" / "metadata.json").read_text())
    assert meta["command"][:2] == ["vkbd", "train"] or meta["command"][0].endswith("vkbd")
    phrases = tmp_path / "ph.txt"
    phrases.write_text("the cat\n")
    sim = run_cli("simulate", ROOT / "layouts" / "dudley2019-hex.json", phrases, "--condition", "surface", "--policy", tmp_path / "shipped",
                  "--hands", "1", "-o", tmp_path / "traces.csv")
    assert sim.returncode == 0, sim.stderr
    assert (tmp_path / "traces.csv").is_file()


def test_the_pointing_lab_trains_and_exports_a_policy(tmp_path):
    cfg = small_config(tmp_path, "lab", lab=True, hidden=(32, 32))
    state, chosen = sac.train(cfg)
    meta = json.loads((chosen / "metadata.json").read_text())
    assert meta["config"]["lab"] is True and meta["hidden"] == [32, 32]
    assert state.stage_done["2"].steps == 800


def test_sb3_internals_are_touched_in_sb3_compat_only():
    uses = [f"{p.relative_to(ROOT)}:{n}" for p in (ROOT / "vkbd").rglob("*.py") if p.name != "sb3_compat.py"
            for n, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
            if re.search(r"\bmodel\._|\._update_features_extractor|\._last_obs|\._n_updates", line)]
    assert uses == []


def test_crossq_trains_resumes_and_exports_the_actor_it_acted_with(tmp_path, monkeypatch):
    """CrossQ's actor normalises each layer's input (batch renormalisation); the export folds that into
    the plain actor, which must give the actions CrossQ's own actor gives at inference."""
    import torch

    from vkbd.policy.actor import Actor, actor_state_from_sb3

    cfg = _interrupted_run(tmp_path, monkeypatch, algorithm="crossq", hidden=(32, 32), critic_hidden=(48, 48))
    Run(cfg, resume=True).execute()
    assert read_state(tmp_path / "run")["stage_done"]["2"]["steps"] == 800
    pol = load_policy(tmp_path / "run" / "policy", "mid-air")
    assert pol.metadata["config"]["algorithm"] == "crossq" and pol.metadata["hidden"] == [32, 32]
    assert "sb3-contrib" in pol.metadata["versions"]

    run = Run(small_config(tmp_path, "fresh", algorithm="crossq", hidden=(32, 32)), resume=False)
    run.build_model(1)
    model = run.model
    assert run.critic_bound is None  # CrossQ has no target critic
    model.learn(total_timesteps=800, reset_num_timesteps=False)
    norms = [m for m in model.actor.latent_pi if hasattr(m, "ra_mean")]
    assert norms and all(float(m.ra_var.sub(1).abs().max()) > 1e-3 for m in norms)  # statistics have moved
    actor = Actor(41, 7, (32, 32))
    actor.load_state_dict(actor_state_from_sb3(model.actor))
    model.actor.set_training_mode(False)
    obs = torch.randn(64, 41) * 2
    with torch.no_grad():
        mean, log_std, _ = model.actor.get_action_dist_params(obs)
        latent = actor.latent_pi(obs)
        assert torch.allclose(actor.mu(latent), mean, atol=1e-5)
        assert torch.allclose(actor.log_std(latent).clamp(-20, 2), log_std, atol=1e-5)
        assert torch.allclose(actor.act(obs, deterministic=True), model.actor(obs, deterministic=True), atol=1e-5)


def test_the_sac_export_is_its_actor_unchanged(tmp_path):
    from vkbd.policy.actor import actor_state_from_sb3

    run = Run(small_config(tmp_path, hidden=(32, 32)), resume=False)
    run.build_model(1)
    exported = actor_state_from_sb3(run.model.actor)
    own = {k: v for k, v in run.model.actor.state_dict().items() if k.startswith(("latent_pi.", "mu.", "log_std."))}
    assert exported.keys() == own.keys() and all(torch_equal(exported[k], own[k]) for k in own)


def torch_equal(a, b) -> bool:
    import torch

    return a.dtype == b.dtype and torch.equal(a, b)
