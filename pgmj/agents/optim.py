"""The one optimiser: Adam as torch or as Keras computes it, or SGD, with a step count for each seed.

A parameter's dim 0 indexes seeds when the optimiser is built with ``seeds=B``
(`pgmj.agents.seeds.Seeds` stacks B agents' weights that way), and every seed
has its own step count t (a seed that has left a batch, or joined from a
checkpoint, keeps its own). Built without `seeds`, as an agent builds it over
its own weights, there is one count.

| kind    | update (g the gradient, t the seed's step count)                                  |
|---------|-----------------------------------------------------------------------------------|
| `torch` | torch.optim.Adam: θ ← θ − lr/(1 − β1^t) · m / (sqrt(v)/sqrt(1 − β2^t) + ε)        |
| `keras` | Keras's Adam, ε outside the bias correction (`pgmj.agents.keras`):                 |
|         | θ ← θ − lr·sqrt(1 − β2^t)/(1 − β1^t) · m / (sqrt(v) + ε)                          |
| `sgd`   | θ ← θ − lr · g                                                                    |

m ← β1 m + (1 − β1) g and v ← β2 v + (1 − β2) g², in torch's multi-tensor
(`_foreach`) ops; torch's kind uses `lerp` for m, as torch's Adam does, so a
seed's numbers are those of torch.optim.Adam's single-tensor path.
"""

import numpy as np
import torch

KINDS = ("torch", "keras", "sgd")


class Optimizer:
    """`kind` (`KINDS`) with per-seed step counts; param groups as torch's (lr, betas, eps per group).

    Not a `torch.optim.Optimizer`: building one of those imports torch._dynamo (2.3 s of every command's
    start, measured), and nothing of its machinery is used here (checkpoints hold `seed_state`)."""

    def __init__(self, params, kind: str = "torch", lr: float = 0.001, betas=(0.9, 0.999), eps: float = 1e-8,
                 seeds: int | None = None):
        if kind not in KINDS:
            raise ValueError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
        self.kind, self.seeds = kind, seeds
        self.steps = np.zeros(() if seeds is None else seeds)
        self.defaults = dict(lr=lr, betas=betas, eps=eps)
        params = list(params)
        groups = params if params and isinstance(params[0], dict) else [{"params": params}]
        self.param_groups = [{**self.defaults, **group, "params": list(group["params"])} for group in groups]
        self.state = {}  # parameter -> {"exp_avg", "exp_avg_sq"}; tensors hash by identity

    def stacked(self, names: dict, stacked: dict, seeds: int) -> "Optimizer":
        """This optimiser's groups over `stacked` {name: (seeds, ...) tensor}, `names` {id(parameter): name}."""
        groups = [{**{k: v for k, v in group.items() if k != "params"},
                   "params": [stacked[names[id(p)]] for p in group["params"]]} for group in self.param_groups]
        return Optimizer(groups, self.kind, seeds=seeds)

    def moments(self, p) -> dict:
        state = self.state.setdefault(p, {})
        if not state:
            state["exp_avg"], state["exp_avg_sq"] = torch.zeros_like(p), torch.zeros_like(p)
        return state

    def _per_seed(self, values: np.ndarray, p) -> torch.Tensor:
        scalar = torch.from_numpy(np.asarray(values)).to(p.dtype)
        return scalar if self.seeds is None else scalar.view((-1,) + (1,) * (p.dim() - 1))

    @torch.no_grad()
    def step(self, closure=None):
        loss = None if closure is None else closure()
        entries = [(p, group) for group in self.param_groups for p in group["params"] if p.grad is not None]
        if not entries:
            return loss
        if self.kind == "sgd":
            for p, group in entries:
                p.sub_(group["lr"] * p.grad)
            return loss
        params, grads = [p for p, _ in entries], [p.grad for p, _ in entries]
        beta1, beta2 = entries[0][1]["betas"]
        self.steps = self.steps + 1
        t = self.steps
        ms = [self.moments(p)["exp_avg"] for p in params]
        vs = [self.moments(p)["exp_avg_sq"] for p in params]
        if self.kind == "keras":
            torch._foreach_mul_(ms, beta1)
            torch._foreach_add_(ms, grads, alpha=1 - beta1)
        else:
            torch._foreach_lerp_(ms, grads, 1 - beta1)
        torch._foreach_mul_(vs, beta2)
        torch._foreach_addcmul_(vs, grads, grads, value=1 - beta2)
        denominators = torch._foreach_sqrt(vs)
        if self.kind == "keras":
            sizes = [self._per_seed(g["lr"] * np.sqrt(1 - beta2 ** t) / (1 - beta1 ** t), p) for p, g in entries]
        else:
            torch._foreach_div_(denominators, [self._per_seed(np.sqrt(1 - beta2 ** t), p) for p in params])
            sizes = [self._per_seed(g["lr"] / (1 - beta1 ** t), p) for p, g in entries]
        torch._foreach_add_(denominators, [group["eps"] for _, group in entries])
        updates = torch._foreach_mul(ms, sizes)
        torch._foreach_div_(updates, denominators)
        torch._foreach_sub_(params, updates)
        return loss

    # Checkpoints hold one seed's state: {"step": t, name: {"exp_avg", "exp_avg_sq"}} (the format since issue 14).
    def seed_state(self, i: int, names: dict) -> dict:
        if self.kind == "sgd":
            return {}
        return {"step": float(self.steps[i]), **{names[id(p)]: {k: v[i].clone() for k, v in self.moments(p).items()}
                                                 for group in self.param_groups for p in group["params"]}}

    def load_seed(self, i: int, saved: dict, names: dict):
        if self.kind == "sgd" or not saved:
            return
        self.steps[i] = saved["step"]
        for group in self.param_groups:
            for p in group["params"]:
                for key, value in self.moments(p).items():
                    value[i] = saved[names[id(p)]][key]

    def select(self, keep, stacked: dict, names: dict) -> "Optimizer":
        """The optimiser of seeds `keep` (indices) only, over their re-stacked weights `stacked`."""
        new = self.stacked(names, stacked, len(keep))
        new.steps = self.steps[keep]
        for old_group, group in zip(self.param_groups, new.param_groups):
            for old, p in zip(old_group["params"], group["params"]):
                if self.state.get(old):
                    new.state[p] = {k: v[keep].clone() for k, v in self.state[old].items()}
        return new

