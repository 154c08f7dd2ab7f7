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
    """SB3's `model.actor` state dict -> ours (same parameter names, contiguous CPU copies)."""
    keep = ("latent_pi.", "mu.", "log_std.")
    return {k: v.detach().cpu().contiguous().clone() for k, v in sac_actor.state_dict().items() if k.startswith(keep)}
