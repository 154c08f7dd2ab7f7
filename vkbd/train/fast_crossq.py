"""CrossQ's update made cheaper on a CPU, with the same arithmetic.

Two costs of sb3-contrib's CrossQ update on one CPU thread that its algorithm does not need
(benchmarks/learner_update.py times the update with both removed against sb3-contrib's):

- its batch renormalisation takes the batch variance with `Tensor.var(dim=0)`, which on a CPU is about
  six times slower than the same sum of squared deviations written out (a tenth of a training run);
- Adam steps each parameter tensor on its own; `fused=True` steps them all in one kernel.

`BatchRenorm1dFast` is sb3-contrib's `BatchRenorm1d` with its forward written out: the same state
(running mean and variance, step count, scale and bias), the same statistics and the same outputs to
float rounding, so a trained network, its checkpoint and its export are what they would be.
"""

from __future__ import annotations

import torch
from sb3_contrib.common.torch_layers import BatchRenorm1d


class BatchRenorm1dFast(BatchRenorm1d):
    """`BatchRenorm1d` (Ioffe 2017, as sb3-contrib has it) with the batch variance written out."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.training:
            batch_mean = x.mean(dim=0)
            batch_var = (x - batch_mean).square().sum(dim=0) / (x.shape[0] - 1)  # unbiased, as Tensor.var
            if self.steps > self.warmup_steps:
                running_std = (self.ra_var + self.eps).sqrt()
                r = ((batch_var + self.eps).sqrt() / running_std).detach().clamp(1 / self.rmax, self.rmax)
                d = ((batch_mean - self.ra_mean) / running_std).detach().clamp(-self.dmax, self.dmax)
                mean = batch_mean - d * batch_var.sqrt() / r
                var = batch_var / r**2
            else:
                mean, var = batch_mean, batch_var
            with torch.no_grad():
                self.ra_mean += self.momentum * (batch_mean - self.ra_mean)
                self.ra_var += self.momentum * (batch_var - self.ra_var)
            self.steps += 1
        else:
            mean, var = self.ra_mean, self.ra_var
        x = (x - mean) / (var + self.eps).sqrt()
        return self.scale * x + self.bias if self.affine else x


def use_fast_batch_renorm(module: torch.nn.Module) -> int:
    """Give every `BatchRenorm1d` in `module` the written-out forward (in place: its parameters, buffers
    and the optimisers that hold them are untouched); returns how many layers changed."""
    changed = 0
    for layer in module.modules():
        if type(layer) is BatchRenorm1d:
            layer.__class__ = BatchRenorm1dFast
            changed += 1
    return changed


def fused_adam_kwargs() -> dict:
    """CrossQ's Adam (β₁ 0.5, its paper's and sb3-contrib's), stepping all tensors in one fused kernel."""
    return {"betas": (0.5, 0.999), "fused": True}
