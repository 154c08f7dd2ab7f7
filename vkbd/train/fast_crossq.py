"""CrossQ's update made cheaper on a CPU, with the same arithmetic.

Costs of sb3-contrib's CrossQ update on one CPU thread that its algorithm does not need
(benchmarks/learner_update.py times the update with them removed against sb3-contrib's):

- its batch renormalisation is written as a dozen tensor operations, each a pass over the batch, forward
  and again in autograd's backward (a third of an update at 128 × 128, more than the matrix products);
  `Tensor.var(dim=0)` alone is about six times slower on a CPU than the sum of squared deviations;
- Adam steps each parameter tensor on its own; `fused=True` steps them all in one kernel.

`BatchRenorm1dFast` is sb3-contrib's `BatchRenorm1d` with the same state (running mean and variance,
step count, scale and bias), statistics and outputs to float rounding, so a trained network, its
checkpoint and its export are what they would be. Its training-mode forward takes one of two paths:

- in the warm-up (batch statistics) it is a batch norm, so PyTorch's fused `batch_norm` kernel computes
  it, forward and backward: that kernel normalises by the biased variance, which with ε and the scale
  rescaled by (n − 1)/n and its square root is the unbiased normalisation the layer defines;
- after it (renormalised by the clipped r and d) a `torch.autograd.Function` whose backward is the
  layer's gradient written out in a few passes.

In evaluation mode it is one fused multiply-add with the running statistics folded into scale and bias.

SB3 switches modes with `Module.train`, which walks every submodule through `nn.Module.__setattr__`, six
times an update and once per env step (half a millisecond each on one thread): `use_quick_modes` sets the
same flags from lists made once.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from sb3_contrib.common.torch_layers import BatchRenorm1d


class _Renormalised(torch.autograd.Function):
    """Batch renormalisation after the warm-up: y = scale · (x − m) / s + bias, with m = μ − d·σ/r and
    s² = σ²/r² + ε from the batch mean μ and unbiased variance σ², r and d clipped and held constant
    (Ioffe 2017), as in `BatchRenorm1d`. Updates the running statistics as that layer does."""

    @staticmethod
    def forward(ctx, x, scale, bias, ra_mean, ra_var, eps: float, momentum: float, rmax: float, dmax: float):
        n = x.shape[0]
        mean = x.mean(dim=0)
        centred = x - mean
        var = centred.square().sum(dim=0) / (n - 1)
        running_std = (ra_var + eps).sqrt()
        r = ((var + eps).sqrt() / running_std).clamp(1 / rmax, rmax)
        d = ((mean - ra_mean) / running_std).clamp(-dmax, dmax)
        std = var.sqrt()
        s = (var / r.square() + eps).sqrt()
        xhat = (centred + d * std / r) / s
        with torch.no_grad():
            ra_mean += momentum * (mean - ra_mean)
            ra_var += momentum * (var - ra_var)
        ctx.save_for_backward(centred, xhat, s, scale, r, d, std)
        return torch.addcmul(bias, xhat, scale)

    @staticmethod
    def backward(ctx, grad):
        centred, xhat, s, scale, r, d, std = ctx.saved_tensors
        n = grad.shape[0]
        grad_bias = grad.sum(dim=0)
        grad_scale = (grad * xhat).sum(dim=0)
        gain = scale / s
        grad_m = -grad_bias * gain  # through m = μ − d·σ/r (dm/dμ = 1)
        grad_s = -grad_scale * gain
        grad_var = grad_s / (2 * s * r.square()) - grad_m * d / (2 * r * std)  # through s and m
        grad_x = torch.addcmul(grad * gain + grad_m / n, centred, 2 * grad_var / (n - 1))
        return grad_x, grad_scale, grad_bias, None, None, None, None, None, None


class BatchRenorm1dFast(BatchRenorm1d):
    """`BatchRenorm1d` (Ioffe 2017, as sb3-contrib has it) computed in fused kernels."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training:
            gain = (self.ra_var + self.eps).rsqrt()
            if self.affine:
                gain = gain * self.scale
                return torch.addcmul(self.bias - self.ra_mean * gain, x, gain)
            return torch.addcmul(-self.ra_mean * gain, x, gain)
        renormalised = int(self.steps) > self.warmup_steps
        self.steps.add_(1)
        scale = self.scale if self.affine else torch.ones_like(self.ra_mean)
        bias = self.bias if self.affine else torch.zeros_like(self.ra_mean)
        if renormalised:
            return _Renormalised.apply(x, scale, bias, self.ra_mean, self.ra_var, self.eps, self.momentum,
                                       self.rmax, self.dmax)
        n = x.shape[0]
        biased = (n - 1) / n  # var_unbiased + ε = (var_biased + ε·(n−1)/n) · n/(n−1)
        return F.batch_norm(x, self.ra_mean, self.ra_var, scale * math.sqrt(biased), bias, training=True,
                            momentum=self.momentum, eps=self.eps * biased)


def use_fast_batch_renorm(module: torch.nn.Module) -> int:
    """Give every `BatchRenorm1d` in `module` the fused forward (in place: its parameters, buffers and
    the optimisers that hold them are untouched); returns how many layers changed."""
    changed = 0
    for layer in module.modules():
        if type(layer) is BatchRenorm1d:
            layer.__class__ = BatchRenorm1dFast
            changed += 1
    return changed


def _set_flags(modules: list[torch.nn.Module], mode: bool) -> None:
    for m in modules:
        m.__dict__["training"] = mode  # what `Module.train(mode)` sets, without its walk and `__setattr__`


def use_quick_modes(policy: torch.nn.Module) -> None:
    """Give a CrossQ policy's mode switches (`set_training_mode` of the policy, its actor and critic, and
    their `set_bn_training_mode`) the same effect from lists made once. Call after the networks are built."""

    def quick(owner: torch.nn.Module, name: str, modules: list[torch.nn.Module]) -> None:
        owner.__dict__[name] = lambda mode: _set_flags(modules, mode)

    for part in (policy.actor, policy.critic):
        quick(part, "set_bn_training_mode", [m for m in part.modules() if isinstance(m, BatchRenorm1d)])
        quick(part, "set_training_mode", list(part.modules()))
    quick(policy, "set_training_mode", list(policy.modules()))  # the policy, its actor's and critic's modules


def fused_adam_kwargs() -> dict:
    """CrossQ's Adam (β₁ 0.5, its paper's and sb3-contrib's), stepping all tensors in one fused kernel."""
    return {"betas": (0.5, 0.999), "fused": True}
