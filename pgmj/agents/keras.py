"""The two Keras defaults the seed's actor-critic listing relies on without saying so.

- `glorot_uniform_`: Keras's Dense layers start with glorot-uniform kernels,
  W ~ U[−l, l] with l = sqrt(6 / (fan_in + fan_out)), and zero biases (torch's
  nn.Linear draws both from U[±1/sqrt(fan_in)]: ±0.50 against ±0.21 on the
  Dense(128) layer over 4 inputs).
- `KerasAdam`: Keras's Adam puts ε outside the bias correction of v:

      m ← β1 m + (1 − β1) g,   v ← β2 v + (1 − β2) g²
      θ ← θ − lr · sqrt(1 − β2^t) / (1 − β1^t) · m / (sqrt(v) + ε)

  with ε = 1e-7 by default; torch's Adam divides by sqrt(v / (1 − β2^t)) + ε,
  i.e. uses a larger effective ε early on (ε / sqrt(1 − β2^t) in torch's terms).
"""

import math

import torch
from torch import nn


def glorot_uniform_(module: nn.Module) -> nn.Module:
    """Every nn.Linear in `module`: glorot-uniform weight, zero bias (Keras's Dense defaults)."""
    for layer in module.modules():
        if isinstance(layer, nn.Linear):
            nn.init.xavier_uniform_(layer.weight)
            nn.init.zeros_(layer.bias)
    return module


class KerasAdam(torch.optim.Optimizer):
    """Adam as Keras computes it (see the module docstring); defaults are Keras's."""

    def __init__(self, params, lr: float = 0.001, betas=(0.9, 0.999), eps: float = 1e-7):
        super().__init__(params, dict(lr=lr, betas=betas, eps=eps))

    @torch.no_grad()
    def step(self, closure=None):
        loss = None if closure is None else closure()
        for group in self.param_groups:
            beta1, beta2 = group["betas"]
            for parameter in group["params"]:
                if parameter.grad is None:
                    continue
                state = self.state[parameter]
                if not state:
                    state["step"] = torch.zeros((), dtype=torch.float64)
                    state["exp_avg"] = torch.zeros_like(parameter)
                    state["exp_avg_sq"] = torch.zeros_like(parameter)
                state["step"] += 1
                t = float(state["step"])
                m, v = state["exp_avg"], state["exp_avg_sq"]
                m.mul_(beta1).add_(parameter.grad, alpha=1 - beta1)
                v.mul_(beta2).addcmul_(parameter.grad, parameter.grad, value=1 - beta2)
                step_size = group["lr"] * math.sqrt(1 - beta2 ** t) / (1 - beta1 ** t)
                parameter.addcdiv_(m, v.sqrt().add_(group["eps"]), value=-step_size)
        return loss


def adam(params, kind: str, lr: float, eps: float):
    """`kind` "keras" (KerasAdam) or "torch" (torch.optim.Adam), β = (0.9, 0.999) for both."""
    if kind == "keras":
        return KerasAdam(params, lr=lr, eps=eps)
    return torch.optim.Adam(params, lr=lr, eps=eps)
