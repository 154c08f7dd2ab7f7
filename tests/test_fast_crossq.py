"""The cheaper CrossQ update computes what sb3-contrib's computes."""

import copy

import pytest
import torch
from sb3_contrib.common.torch_layers import BatchRenorm1d

from vkbd.train.fast_crossq import BatchRenorm1dFast, use_fast_batch_renorm


def _pair(steps: int) -> tuple[BatchRenorm1d, BatchRenorm1d]:
    torch.manual_seed(0)
    reference = BatchRenorm1d(24, warmup_steps=10)
    with torch.no_grad():  # a layer that has learnt something: not the identity
        reference.scale.uniform_(0.5, 2.0)
        reference.bias.normal_()
        reference.ra_mean.normal_()
        reference.ra_var.uniform_(0.2, 3.0)
        reference.steps.fill_(steps)
    fast = copy.deepcopy(reference)
    assert use_fast_batch_renorm(fast) == 1 and type(fast) is BatchRenorm1dFast
    return reference, fast


@pytest.mark.parametrize("steps", [0, 11], ids=["batch statistics (warm-up)", "renormalised (after it)"])
def test_the_fast_batch_renorm_gives_the_same_outputs_statistics_and_gradients(steps):
    reference, fast = _pair(steps)
    x = (torch.randn(256, 24) * 3 + 1).requires_grad_(True)
    x_fast = x.detach().clone().requires_grad_(True)
    out, out_fast = reference(x), fast(x_fast)
    torch.testing.assert_close(out_fast, out, rtol=1e-5, atol=1e-5)
    (out * torch.linspace(-1, 1, 24)).square().sum().backward()
    (out_fast * torch.linspace(-1, 1, 24)).square().sum().backward()
    torch.testing.assert_close(x_fast.grad, x.grad, rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(fast.scale.grad, reference.scale.grad, rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(fast.bias.grad, reference.bias.grad, rtol=1e-4, atol=1e-4)
    for name in ("ra_mean", "ra_var", "steps"):
        torch.testing.assert_close(getattr(fast, name), getattr(reference, name), rtol=1e-6, atol=1e-6)
    assert int(fast.steps) == steps + 1

    reference.eval(), fast.eval()
    with torch.no_grad():
        torch.testing.assert_close(fast(x), reference(x), rtol=1e-5, atol=1e-5)


def test_crossq_learners_use_the_fast_layers_and_a_fused_adam(tmp_path):
    from vkbd.layout import load_layout
    from vkbd.paths import default_layout_path
    from vkbd.train.config import TrainConfig
    from vkbd.train.sac import make_learner, stage_batch
    from vkbd.train.vec_env import TypingVecEnv

    cfg = TrainConfig(out=str(tmp_path / "run"), n_envs=2, buffer_size=1000, algorithm="crossq", hidden=(32, 32))
    env = TypingVecEnv(stage_batch(cfg, load_layout(default_layout_path()), 1, None))
    model = make_learner(cfg, env, 0)
    layers = [m for m in model.policy.modules() if isinstance(m, BatchRenorm1d)]
    assert layers and all(type(m) is BatchRenorm1dFast for m in layers)
    for optimizer in (model.actor.optimizer, model.critic.optimizer):
        assert all(g["fused"] and g["betas"] == (0.5, 0.999) for g in optimizer.param_groups)


def test_a_checkpoint_of_an_unfused_optimiser_resumes_fused():
    from vkbd.train.checkpoint import _load_optimizer

    params = [torch.nn.Parameter(torch.randn(3, 2)), torch.nn.Parameter(torch.randn(2))]
    plain = torch.optim.Adam(params, lr=1e-3, betas=(0.5, 0.999))
    sum(p.square().sum() for p in params).backward()
    plain.step()
    fused = torch.optim.Adam(params, lr=1e-3, betas=(0.5, 0.999), fused=True)
    _load_optimizer(fused, plain.state_dict())
    assert fused.param_groups[0]["fused"] is True
    torch.testing.assert_close(fused.state[params[0]]["exp_avg"], plain.state[params[0]]["exp_avg"])
    fused.step()  # and it steps with the loaded moments


def _crossq(tmp_path, quick: bool):
    import numpy as np
    from stable_baselines3.common.logger import configure

    from vkbd.layout import load_layout
    from vkbd.paths import default_layout_path
    from vkbd.train.config import TrainConfig
    from vkbd.train.sac import make_learner, stage_batch
    from vkbd.train.vec_env import TypingVecEnv

    cfg = TrainConfig(out=str(tmp_path / "run"), n_envs=2, buffer_size=1000, algorithm="crossq", hidden=(32, 32),
                      batch_size=64)
    model = make_learner(cfg, TypingVecEnv(stage_batch(cfg, load_layout(default_layout_path()), 1, None)), 0)
    if not quick:  # back to SB3's own mode switches (the class methods)
        for owner in (model.policy, model.actor, model.critic):
            for name in ("set_training_mode", "set_bn_training_mode"):
                owner.__dict__.pop(name, None)
    model.set_logger(configure(None, [""]))
    rng, rb = np.random.default_rng(0), model.replay_buffer
    for _ in range(200):
        obs = rng.standard_normal((2, rb.obs_shape[0])).astype(np.float32)
        rb.add(obs, obs, rng.uniform(-1, 1, (2, rb.action_dim)).astype(np.float32),
               rng.standard_normal(2).astype(np.float32), np.zeros(2), [{}] * 2)
    return model


def test_the_quick_mode_switches_set_what_module_train_sets(tmp_path):
    model = _crossq(tmp_path, quick=True)
    policy = model.policy
    for mode in (True, False, True):
        policy.set_training_mode(mode)
        assert all(m.training is mode for m in policy.modules())
        model.critic.set_bn_training_mode(not mode)
        for m in model.critic.modules():
            assert m.training is ((not mode) if isinstance(m, BatchRenorm1d) else mode)
        model.actor.set_training_mode(not mode)
        assert all(m.training is (not mode) for m in model.actor.modules())


def test_updates_with_the_quick_mode_switches_are_bit_for_bit_sb3s(tmp_path):
    import numpy as np

    trained = []
    for quick in (True, False):
        model = _crossq(tmp_path / str(quick), quick)
        np.random.seed(1), torch.manual_seed(1)
        model.train(gradient_steps=7, batch_size=64)  # crosses the actor's delayed update twice
        trained.append(model.policy.state_dict())
    quick, plain = trained
    assert quick.keys() == plain.keys()
    for name in quick:
        assert torch.equal(quick[name], plain[name]), name
