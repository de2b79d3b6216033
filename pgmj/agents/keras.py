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

from torch import nn

from pgmj.agents.optim import Optimizer


def glorot_uniform_(module: nn.Module) -> nn.Module:
    """Every nn.Linear in `module`: glorot-uniform weight, zero bias (Keras's Dense defaults)."""
    for layer in module.modules():
        if isinstance(layer, nn.Linear):
            nn.init.xavier_uniform_(layer.weight)
            nn.init.zeros_(layer.bias)
    return module


class KerasAdam(Optimizer):
    """Adam as Keras computes it (see the module docstring): `pgmj.agents.optim.Optimizer` of kind "keras",
    with Keras's defaults."""

    def __init__(self, params, lr: float = 0.001, betas=(0.9, 0.999), eps: float = 1e-7, seeds: int | None = None):
        super().__init__(params, "keras", lr=lr, betas=betas, eps=eps, seeds=seeds)


def adam(params, kind: str, lr: float, eps: float) -> Optimizer:
    """`kind` "keras" (KerasAdam) or "torch" (torch.optim.Adam's update), β = (0.9, 0.999) for both."""
    if kind == "keras":
        return KerasAdam(params, lr=lr, eps=eps)
    return Optimizer(params, "torch", lr=lr, eps=eps)
