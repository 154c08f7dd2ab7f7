"""Training smoke tests: the loop, checkpoint and exact resume, the export. Not quality."""

import json

import numpy as np
import pytest

from conftest import assert_user_error, run_cli
from vkbd.env.noise import MotorNoise
from vkbd.policy.io import load_policy
from vkbd.train import sac
from vkbd.train.sac import Run, TrainConfig


def small_config(tmp_path, **kw):
    return TrainConfig(out=str(tmp_path / "run"), steps={1: 1600, 2: 800}, n_envs=4, gradient_steps=1,
                       learning_starts=400, buffer_size=4000, batch_size=64, log_every_steps=400,
                       checkpoint_every_s=1e9, snapshot_window=5, **kw)


def test_train_interrupt_checkpoint_and_resume(tmp_path, monkeypatch):
    cfg = small_config(tmp_path)
    original = sac.StageCallback._on_step

    def interrupt_at_1000(self):
        if self.run.stage == 1 and self.run.stage_steps() >= 1000:
            raise KeyboardInterrupt  # what Ctrl-C does mid-run
        return original(self)

    monkeypatch.setattr(sac.StageCallback, "_on_step", interrupt_at_1000)
    with pytest.raises(KeyboardInterrupt):
        Run(cfg, resume=False).execute()
    ckpt = tmp_path / "run" / "checkpoint"
    state = json.loads((ckpt / "state.json").read_text())
    assert state["stage_index"] == 0 and 1000 <= state["num_timesteps"] < 1600
    saved_steps = state["num_timesteps"]
    with np.load(ckpt / "replay.npz") as z:
        saved_pos = int(z["pos"])
    # the buffer holds every transition so far except the in-flight one (SB3 calls back before storing it)
    assert saved_pos * cfg.n_envs == saved_steps - cfg.n_envs

    monkeypatch.setattr(sac.StageCallback, "_on_step", original)
    with pytest.raises(Exception, match="already holds a training run"):
        Run(cfg, resume=False)
    run = Run(cfg, resume=True)
    state = run.execute()
    assert state["stage_done"]["1"]["steps"] == 1600  # resumed at saved_steps, not from 0
    assert state["stage_done"]["2"]["steps"] == 800
    assert run.model.num_timesteps == 2400
    log = (tmp_path / "run" / "log.csv").read_text().splitlines()
    assert log[0].startswith("wall_s,step,stage") and len(log) > 3
    # --resume --steps N on a finished run continues its last stage up to N steps
    longer = cfg.model_copy(update={"steps": {1: 1600, 2: 1200}})
    state = Run(longer, resume=True).execute()
    assert state["stage_done"]["2"]["steps"] == 1200 and state["stage_done"]["1"]["steps"] == 1600
    pol = load_policy(tmp_path / "run" / "policy", "mid-air")
    meta = pol.metadata
    assert meta["condition"] == "mid-air" and meta["stages"]["1"]["steps"] == 1600
    for k in ("vkbd", "mujoco", "stable-baselines3", "torch"):
        assert k in meta["versions"]
    assert meta["noise"] == MotorNoise().model_dump() and len(meta["sha256"]) == 64
    assert meta["ent_coef"] > 0
    # a stage-2 run started from the stage-1 checkpoint of another run
    cfg2 = small_config(tmp_path, stages=[2], init_from=str(tmp_path / "run"), condition="surface")
    cfg2 = cfg2.model_copy(update={"out": str(tmp_path / "run2")})
    st = Run(cfg2, resume=False).execute()
    assert st["stage_done"]["2"]["steps"] == 800 and st["init_from"] == str(tmp_path / "run")
    best = load_policy(tmp_path / "run2" / "best-policy", "surface").metadata  # best-so-far snapshot
    assert best["stages"]["2"]["snapshot"] is True and best["stages"]["2"]["steps"] <= 800
    meta2 = load_policy(tmp_path / "run2" / "policy", "surface").metadata
    assert meta2["init_from"] == str(tmp_path / "run")
    assert meta2["stages"]["1"]["steps"] == 1600 and meta2["stages"]["1"]["condition"] == "mid-air"
    # fine-tuning an exported policy (no checkpoint): its actor, fresh critics, other noise; an actor frozen
    # for the whole (critic warm-up) run comes out unchanged, so the weights really were loaded
    cfg3 = small_config(tmp_path, stages=[2], init_from=str(tmp_path / "run2" / "policy"), condition="mid-air",
                        noise=MotorNoise(signal_sd=0.5, constant_sd=0.1), critic_warmup_steps=10_000)
    cfg3 = cfg3.model_copy(update={"out": str(tmp_path / "run3")})
    st3 = Run(cfg3, resume=False).execute()
    assert st3["init_from_policy"]["condition"] == "surface"
    pol3 = load_policy(tmp_path / "run3" / "policy", "mid-air")
    pol2 = load_policy(tmp_path / "run2" / "policy", "surface")
    for k, v in pol2.actor.state_dict().items():
        assert (pol3.actor.state_dict()[k] == v).all(), k
    m3 = pol3.metadata
    assert m3["noise"] == {"signal_sd": 0.5, "constant_sd": 0.1} and m3["stages"]["1"]["steps"] == 1600
    assert m3["init_from_steps"] == 800 + meta2["init_from_steps"] and m3["init_from_policy"]["ent_coef"] == meta2["ent_coef"]
    assert m3["inherited_tolerance_m"] == meta2["stages"]["2"]["tolerance_m"]
    # --init-actor: run2's critics (and tolerance) with the first run's actor on top
    cfg4 = small_config(tmp_path, stages=[2], init_from=str(tmp_path / "run2"), condition="surface",
                        init_actor=str(tmp_path / "run" / "policy"), critic_warmup_steps=10_000,
                        activation_tau_s=0.02)
    cfg4 = cfg4.model_copy(update={"out": str(tmp_path / "run4")})
    Run(cfg4, resume=False).execute()
    pol4 = load_policy(tmp_path / "run4" / "policy", "surface")
    for k, v in pol.actor.state_dict().items():
        assert (pol4.actor.state_dict()[k] == v).all(), k
    assert pol4.metadata["init_actor"]["name"] == pol.name and pol4.metadata["init_from"] == str(tmp_path / "run2")
    assert pol4.arm().activation_tau_s == 0.02  # the run's arm had the lag, and the policy records it


def test_train_cli_errors(tmp_path):
    assert_user_error(run_cli("train", "--stage", "3"), "--stage")
    assert_user_error(run_cli("train", "--condition", "water"), "water")
    assert_user_error(run_cli("train", "--resume", "--out", tmp_path / "none"), "no checkpoint")
    assert_user_error(run_cli("train", "--stage", "2", "--out", tmp_path / "x"), "--init-from")
    assert_user_error(run_cli("train", "--stage", "2", "--init-from", tmp_path, "--out", tmp_path / "x"),
                      "neither a training checkpoint nor a policy")
    assert_user_error(run_cli("train", "--noise-signal", "-1", "--out", tmp_path / "x"), "--noise-signal")
    assert_user_error(run_cli("train", "--init-actor", tmp_path, "--out", tmp_path / "x"), "--init-actor")
    assert_user_error(run_cli("train", "--corpus", tmp_path / "nope.txt", "--out", tmp_path / "y"), "nope.txt")


def test_critic_targets_are_bounded_by_the_largest_return(tmp_path):
    import torch

    run = Run(small_config(tmp_path, stages=[2]), resume=False)
    run.build_model(2)
    model = run.model
    assert model.q_max == 10.0  # stage 2: the correct-key reward is the most an episode can earn
    obs, act = torch.randn(64, 24), torch.rand(64, 7) * 2 - 1
    with torch.no_grad():
        for p in model.critic_target.parameters():
            p.add_(1.0)  # push the target critics' outputs far up
        raw = model.critic(obs, act)[0]
        model.critic.load_state_dict(model.critic_target.state_dict())
        unbounded = model.critic(obs, act)[0]
        bounded = model.critic_target(obs, act)
    assert unbounded.max() > 10.0 and not torch.equal(raw, unbounded)
    assert all(q.max() <= 10.0 for q in bounded) and torch.equal(bounded[0], unbounded.clamp(max=10.0))
