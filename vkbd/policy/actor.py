"""The actor of a trained SAC policy, without SB3 or pickle: weights in safetensors, metadata in JSON.

Same network as SB3's SAC actor (two 256-unit ReLU layers, a mean and a log-std head, tanh squash),
so the exported weights are SB3's own. It stays stochastic at inference, as the paper does. The defaults
are the shipped policies' shape: observation v2 (41 values, `vkbd.env.core.OBS_SIZES`), 7 motors.
"""

from __future__ import annotations

import torch
from torch import nn

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0


class Actor(nn.Module):
    def __init__(self, obs_dim: int = 41, act_dim: int = 7, hidden: tuple[int, ...] = (256, 256)):
        super().__init__()
        layers, last = [], obs_dim
        for h in hidden:
            layers += [nn.Linear(last, h), nn.ReLU()]
            last = h
        self.latent_pi = nn.Sequential(*layers)
        self.mu = nn.Linear(last, act_dim)
        self.log_std = nn.Linear(last, act_dim)

    @torch.no_grad()
    def act(self, obs: torch.Tensor, deterministic: bool = False, generator: torch.Generator | None = None,
            noise: torch.Tensor | None = None) -> torch.Tensor:
        """Squashed Gaussian actions; `noise` (standard normal, one row per observation) replaces the draw
        from `generator`, so a caller can give each row its own random stream."""
        h = self.latent_pi(obs)
        mean = self.mu(h)
        if deterministic:
            return torch.tanh(mean)
        std = self.log_std(h).clamp(LOG_STD_MIN, LOG_STD_MAX).exp()
        if noise is None:
            noise = torch.randn(mean.shape, generator=generator, dtype=mean.dtype)
        return torch.tanh(mean + std * noise)


def actor_state_from_sb3(sac_actor: nn.Module) -> dict[str, torch.Tensor]:
    """SB3's `model.actor` -> our state dict (same parameter names, contiguous CPU copies).

    CrossQ's actor (sb3-contrib) normalises the input of every linear layer with batch renormalisation;
    at inference that is an affine map with the running statistics, folded here into the layer it feeds,
    so the exported actor is the plain network above and acts as CrossQ's did when it collected data."""
    from sb3_contrib.common.torch_layers import BatchRenorm

    linears, pending = [], None  # pending: (a, c) of an affine x -> a * x + c before the next linear
    for module in list(sac_actor.latent_pi) + [None]:
        if module is None or isinstance(module, nn.Linear):
            heads = [sac_actor.mu, sac_actor.log_std] if module is None else [module]
            for lin in heads:
                w, b = lin.weight.detach().double(), lin.bias.detach().double()
                if pending is not None:
                    a, c = pending
                    w, b = w * a[None, :], b + w @ c
                linears.append((w, b))
            pending = None
        elif isinstance(module, BatchRenorm):
            a = module.scale.detach().double() / (module.ra_var.double() + module.eps).sqrt()
            pending = (a, module.bias.detach().double() - a * module.ra_mean.double())
        elif not isinstance(module, nn.ReLU):
            raise TypeError(f"cannot export an actor layer of type {type(module).__name__}")
    *hidden, mu, log_std = linears
    state = {}
    for i, (w, b) in enumerate(hidden):
        state[f"latent_pi.{2 * i}.weight"], state[f"latent_pi.{2 * i}.bias"] = w, b
    state["mu.weight"], state["mu.bias"] = mu
    state["log_std.weight"], state["log_std.bias"] = log_std
    dtype = sac_actor.mu.weight.dtype
    return {k: v.to(dtype).cpu().contiguous() for k, v in state.items()}

