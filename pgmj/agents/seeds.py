"""Every agent's act, loss and update, written once over B seeds × T steps; one seed is B = 1.

`Segments` is the rollout storage, CleanRL's layout: observations (B, T, d),
actions, rewards (B, T), padded after each seed's own length and masked; T is
the agent's `update_every`, or the task's step limit for Monte-Carlo agents.
`Seeds` is B agents of one architecture trained together: their weights stacked
(`pgmj.agents.stacked.Stack`), one optimiser with a step count per seed
(`pgmj.agents.optim.Optimizer`), one backward for the batch. A batch's loss is
the sum of the seeds' losses, so each seed's gradient is its own loss's; no op
mixes seeds, so a seed's numbers do not depend on the others in its batch.

With N envs a seed (`pgmj.training.config.TrainConfig.envs`), a round's `Segments` hold B·N rows, seed-major
(seed b's env n is row b·N + n), and ``segments.envs`` is N. `SeedAgent.update` then hands the agent `EnvRows`,
the `Seeds` seen row by row: its ``params`` {name: (B·N, ...)} repeat each seed's weights N times, its ``agents``
each seed's agent N times, and its ``descend`` takes each seed's loss as the mean of its N rows' losses. An agent
written over rows (its ``batch_loss`` and ``batch_update`` as they are) so trains on N envs a seed unchanged; at
N = 1 `EnvRows` is not used, and nothing changes.

`SeedAgent` is what every agent builds on: an agent's file writes
``batch_loss(params, segments, agents) -> (loss (B,), [terms per seed])`` over
stacked `params` {name: (B, ...)}, once; ``loss(batch)`` and ``update(batch)``
on a one-seed `pgmj.agents.policies.Batch` are that code at B = 1.
"""

import numpy as np
import torch
from torch import nn
from torch.distributions import Categorical, Normal

from pgmj.agents.policies import Batch
from pgmj.agents.returns import FLOAT32_EPS, discounted_cumsum, normalise
from pgmj.agents.stacked import Stack, act_alone, forward, linear, own_params


class Segments:
    """One round's segments of B seeds, padded to T steps: observations (B, T, d), actions, rewards (B, T), ..."""

    def __init__(self, observations, actions, rewards, lengths, next_observations, last_discounts, episode_over=None,
                 *, envs: int = 1):
        self.envs = int(envs)  # rows a seed: B·N rows, seed-major (see the module doc)
        self.observations = torch.as_tensor(observations)
        self.actions = torch.as_tensor(actions)
        self.rewards = torch.as_tensor(rewards)
        self.lengths = np.asarray(lengths)
        self.next_observations = torch.as_tensor(next_observations)
        self.last_discounts = np.asarray(last_discounts, dtype=np.float64)
        # (B,) bool: the segment ended its episode (None: those shorter than T did, the loop cuts at T otherwise)
        self.episode_over = np.asarray(self.lengths < self.rewards.shape[1] if episode_over is None else episode_over,
                                       dtype=bool)
        steps = np.arange(self.rewards.shape[1])
        dtype = self.rewards.dtype
        self.mask = torch.from_numpy(steps[None, :] < self.lengths[:, None]).to(dtype)
        self.count = torch.from_numpy(self.lengths).to(dtype)

    @classmethod
    def of(cls, batch: Batch) -> "Segments":
        """A one-seed `Batch` as B = 1 (its own length T, nothing padded)."""
        return cls(batch.observations[None], batch.actions[None], batch.rewards[None], [len(batch)],
                   batch.next_observation[None], [batch.last_discount], [batch.episode_over])

    def __len__(self):
        return len(self.lengths)

    def subset(self, seeds, steps: int) -> "Segments":
        """Seeds `seeds` (indices), padded to `steps` instead of T."""
        index = torch.from_numpy(seeds)
        return Segments(self.observations[index, :steps], self.actions[index, :steps], self.rewards[index, :steps],
                        self.lengths[seeds], self.next_observations[index], self.last_discounts[seeds],
                        self.episode_over[seeds], envs=self.envs)

    def reduce(self, values, how: str):
        """Each seed's sum (or mean) of the per-step `values` (B, T) over its own steps."""
        total = (values * self.mask).sum(1)
        return total if how == "sum" else total / self.count

    def padded(self, per_seed):
        """(B, T) from a list of length-L_i tensors, zeros after each."""
        out = torch.zeros(self.rewards.shape, dtype=self.rewards.dtype)
        for i, values in enumerate(per_seed):
            out[i, :len(values)] = values
        return out

    def returns(self, gamma: float) -> np.ndarray:
        """G_t (B, T) in float64, 0 after each seed's end (`pgmj.agents.returns.discounted_cumsum`)."""
        return discounted_cumsum(self.rewards.detach().numpy(), gamma)

    def monte_carlo(self, gamma: float, normalise_returns: bool) -> torch.Tensor:
        """`pgmj.agents.returns.monte_carlo_targets` of every seed: G_t, normalised over each seed's own steps."""
        returns = self.returns(gamma)
        if normalise_returns:
            for i, n in enumerate(self.lengths):  # numpy's mean and std over the seed's own steps, as the listing
                row = returns[i, :n]
                returns[i, :n] = (row - np.mean(row)) / (np.std(row) + FLOAT32_EPS)
        return torch.from_numpy(returns).to(self.rewards.dtype) * self.mask

    def gae(self, values, bootstrap, gamma: float, lam: float, normalise_advantages: bool):
        """(GAE(λ) advantages, critic targets A + V), each (B, T); `values` (B, T) and `bootstrap` (B,) detached
        (V(s_T), used only where the last discount is > 0: time limits and cut segments)."""
        bootstrap = torch.where(torch.from_numpy(self.last_discounts > 0), bootstrap, torch.zeros((), dtype=values.dtype))
        seeds, lengths = np.arange(len(self)), self.lengths
        next_values = torch.cat([values[:, 1:], torch.zeros(len(self), 1, dtype=values.dtype)], 1)
        next_values[seeds, lengths - 1] = bootstrap
        deltas = (self.rewards + gamma * next_values - values) * self.mask
        advantages = torch.from_numpy(discounted_cumsum(deltas.numpy(), gamma * lam)).to(values.dtype) * self.mask
        targets = advantages + values
        if normalise_advantages:
            advantages = self.padded([normalise(a[:n]) for a, n in zip(advantages, lengths)])
        return advantages, targets


def seed_terms(segments, policy_loss, value_loss, entropy) -> list[dict]:
    """Each seed's {loss name: value} for the metrics."""
    entropies = segments.reduce(entropy.detach(), "mean").tolist()
    return [{"policy_loss": p, "value_loss": v, "entropy": h}
            for p, v, h in zip(policy_loss.detach().tolist(), value_loss.detach().tolist(), entropies)]


class Seeds:
    """B agents of one architecture trained together: stacked weights, one optimiser, one update a round."""

    def __init__(self, agents):
        self.agents = list(agents)
        self.stack = Stack(self.agents)
        self.names = self.stack.names()
        leader = self.agents[0]
        self.optimizer = None
        if leader.optimizer is not None:
            own = {id(p): name for name, p in leader.named_parameters()}
            self.optimizer = leader.optimizer.stacked(own, self.stack.params, len(self.agents))
        for agent in self.agents:
            agent.__dict__["seeds"] = self  # not a submodule: the agents share it

    def __len__(self):
        return len(self.agents)

    @property
    def params(self) -> dict:
        return self.stack.params

    def select(self, keep) -> "Seeds":
        """The seeds `keep` (indices) only, restacked; their optimiser state kept."""
        old_names = self.names
        new = Seeds.__new__(Seeds)
        new.agents = [self.agents[k] for k in keep]
        new.stack = Stack(new.agents)
        new.names = new.stack.names()
        by_name = dict(new.stack.params)
        new.optimizer = None if self.optimizer is None else self.optimizer.select(np.asarray(keep), by_name, old_names)
        for agent in new.agents:
            agent.__dict__["seeds"] = new
        return new

    def seed_state(self, i: int) -> dict:
        return self.optimizer.seed_state(i, self.names) if self.optimizer is not None else {}

    def load_seed(self, i: int, saved):
        if self.optimizer is not None and saved:
            self.optimizer.load_seed(i, saved, self.names)

    def zero_grad(self):
        for p in self.params.values():
            p.grad = None

    def descend(self, loss=None):
        """Backward of the seeds' summed `loss` (None: the gradients are in place), each seed's gradient
        clipped to its own norm (torch.nn.utils.clip_grad_norm_, seed by seed), one optimiser step."""
        if loss is not None:
            self.zero_grad()
            loss.sum().backward()
        max_norm = getattr(self.agents[0].config, "max_grad_norm", 0.0)
        if max_norm > 0:
            grads = [p.grad for p in self.params.values() if p.grad is not None]
            total = torch.cat([g.flatten(1) for g in grads], 1).norm(dim=1)
            coefficient = (max_norm / (total + 1e-6)).clamp(max=1.0)
            for g in grads:
                g.mul_(coefficient.view((-1,) + (1,) * (g.dim() - 1)))
        self.optimizer.step()


class EnvRows:
    """`Seeds` with N envs a seed, seen row by row (see the module doc): B·N rows, seed-major."""

    def __init__(self, seeds: Seeds, envs: int):
        self.seeds, self.envs = seeds, int(envs)
        self.agents = [agent for agent in seeds.agents for _ in range(self.envs)]
        self.optimizer = seeds.optimizer

    def __len__(self):
        return len(self.agents)

    @property
    def params(self) -> dict:
        """{name: (B·N, ...)}: each seed's weights N times, as they are now (re-read after each step)."""
        return {name: p.repeat_interleave(self.envs, 0) for name, p in self.seeds.params.items()}

    def zero_grad(self):
        self.seeds.zero_grad()

    def row_losses(self, loss):
        """Each row's share of its seed's loss: the seed's loss is the mean of its N rows'."""
        return loss / self.envs

    def descend(self, loss=None):
        """`Seeds.descend` on each seed's loss, the mean of its rows' `loss` (B·N,)."""
        self.seeds.descend(None if loss is None else loss.view(-1, self.envs).mean(1))


class SeedAgent(nn.Module):
    """The base of every agent: ``act``, ``loss`` and ``update`` through the batched code (see the module)."""

    # Monte-Carlo segments are whole episodes, padded to the step limit; seeds are updated in buckets of
    # padded length 2^k ≥ their own length (each seed's bucket depends on its episode only), not all at T.
    MIN_BUCKET = 32

    def fit_envs(self, envs: int):
        """Shape the buffers that follow N, the envs a seed, for `envs` (before the agent is stacked): none here;
        PPO's rollout buffers follow it (`pgmj.agents.ppo.PPO.fit_envs`)."""

    def policy_trunk(self):
        """(the policy's trunk module, its parameter prefix)."""
        return self.actor_trunk, "actor_trunk."

    @torch.no_grad()
    def act(self, observation: np.ndarray, greedy: bool = False):
        """(env action, the action as the score function sees it), `pgmj.agents.stacked.ActionSampler` alone."""
        return act_alone(self, observation, greedy)

    def distribution(self, observations):
        """π(·|s) of this one seed, from its own modules."""
        trunk, _ = self.policy_trunk()
        return self.head(trunk(observations))

    def policy_distribution(self, params, observations):
        """π(·|s) of every seed and step, from stacked `params`."""
        trunk, prefix = self.policy_trunk()
        features = forward(trunk, prefix, observations, params)
        if self.head.discrete:
            return Categorical(logits=linear(features, params["head.logits.weight"], params["head.logits.bias"]),
                               validate_args=False)
        mean = linear(features, params["head.mean.weight"], params["head.mean.bias"])
        return Normal(mean, params["head.log_std"].unsqueeze(1).exp().expand_as(mean), validate_args=False)

    def policy_terms(self, params, segments):
        """(log π(a|s), H[π(·|s)]), each (B, T)."""
        distribution = self.policy_distribution(params, segments.observations)
        return self.head.log_prob(distribution, segments.actions), self.head.entropy(distribution)

    def loss(self, batch: Batch, *fixed):
        """(the loss to descend, {loss name: value}) on one seed's `batch`: `batch_loss` at B = 1."""
        fixed = [value[None] for value in fixed]
        loss, terms = self.batch_loss(own_params(self), Segments.of(batch), [self], *fixed)
        return loss[0], terms[0]

    def update(self, batch):
        """One update: on this seed's `Batch` (it is then trained alone), or on `Segments` of every seed it is
        trained with (`Seeds`); returns {loss name: value}, or one such dict a seed (a row: `EnvRows`)."""
        if isinstance(batch, Batch):
            seeds = self.__dict__.get("seeds")
            if seeds is None:
                seeds = Seeds([self])
            if len(seeds) != 1:
                raise ValueError(f"this agent trains with {len(seeds) - 1} other seeds: update it on their Segments")
            return seeds.agents[0].batch_update(seeds, Segments.of(batch))[0]
        seeds = self.__dict__["seeds"]
        return self.batch_update(seeds if batch.envs == 1 else EnvRows(seeds, batch.envs), batch)

    def batch_update(self, seeds: Seeds, segments: Segments) -> list[dict]:
        """One gradient step for every seed on its segment."""
        if self.update_every:
            loss, terms = self.batch_loss(seeds.params, segments, seeds.agents)
            seeds.descend(loss)
            return terms
        seeds.zero_grad()
        terms = [None] * len(segments)
        limit = segments.rewards.shape[1]
        buckets = np.minimum(limit, np.maximum(self.MIN_BUCKET, 2 ** np.ceil(np.log2(segments.lengths)))).astype(int)
        for steps in np.unique(buckets):
            rows = np.flatnonzero(buckets == steps)
            params = {name: p[torch.from_numpy(rows)] for name, p in seeds.params.items()}
            loss, bucket_terms = self.batch_loss(params, segments.subset(rows, int(steps)),
                                                 [seeds.agents[i] for i in rows])
            if isinstance(seeds, EnvRows):
                loss = seeds.row_losses(loss)
            loss.sum().backward()  # each seed's rows get its gradient exactly once (others add exact zeros)
            for i, seed_terms_ in zip(rows, bucket_terms):
                terms[i] = seed_terms_
        seeds.descend(None)
        return terms
