"""Batched updates: every lane's segment in one forward/backward, with masks, then one optimiser step.

Each learner computes exactly its agent's loss (`pgmj.agents.*`), lane by
lane, on segments padded to a fixed length T (the agent's `update_every`, or
the task's step limit for Monte-Carlo agents), so that a lane's padded shapes,
and so its rounding, never depend on the other lanes. The per-lane targets
(Monte-Carlo returns, GAE) come from the same functions the agents use
(`pgmj.agents.returns`), one lane at a time. The loss of the batch is the sum
of the lanes' losses, so each lane's gradient is its own loss's gradient.

| agent              | loss (per lane, masked)                                       | optimiser        |
|--------------------|---------------------------------------------------------------|------------------|
| `reinforce`        | −Σ (G − b) log π + c_V Σ (G − V)² − c_H Σ H                   | Adam (Keras's or torch's) |
| `actor-critic`     | −Σ A log π + c_V Σ ℓ(V, target) − c_H Σ H, A = MC or GAE        | Adam             |
| `ppo`              | `epochs` steps of the clipped surrogate on fixed GAE targets  | torch Adam       |
| `linear-reinforce` | right: −Σ G log π(a|s), SGD; as-written: the agent's own numpy loop, lane by lane | — |
"""

import numpy as np
import scipy.signal
import torch
from torch.nn import functional as F

from pgmj.agents.keras import KerasAdam
from pgmj.agents.linear import sigmoid_policy
from pgmj.agents.policies import CategoricalHead
from pgmj.agents.ppo import LOG_RATIO_MAX
from pgmj.agents.returns import monte_carlo_targets, normalise
from pgmj.agents.reinforce import RUNNING_BASELINE_DECAY
from pgmj.training.lockstep.nets import LOG_SQRT_2PI, actor_trunk, forward, linear


class Segments:
    """One round's segments of B lanes, padded to T steps: observations (B, T, d), actions, rewards (B, T), ..."""

    def __init__(self, observations, actions, rewards, lengths, next_observations, last_discounts, discrete):
        self.arrays = (observations, actions, rewards, lengths, next_observations, last_discounts, discrete)
        self.observations = torch.from_numpy(observations)
        self.actions = torch.from_numpy(actions.astype(np.int64) if discrete else actions)
        self.rewards = rewards
        self.lengths = lengths
        steps = np.arange(rewards.shape[1])
        self.mask = torch.from_numpy((steps[None, :] < lengths[:, None]).astype(np.float32))
        self.count = torch.from_numpy(lengths.astype(np.float32))
        self.next_observations = torch.from_numpy(next_observations)
        self.last_discounts = last_discounts

    def subset(self, lanes, steps: int) -> "Segments":
        """Lanes `lanes`, padded to `steps` instead of T."""
        observations, actions, rewards, lengths, next_observations, last_discounts, discrete = self.arrays
        return Segments(np.ascontiguousarray(observations[lanes, :steps]),
                        np.ascontiguousarray(actions[lanes, :steps]), np.ascontiguousarray(rewards[lanes, :steps]),
                        lengths[lanes], next_observations[lanes], last_discounts[lanes], discrete)

    def reduce(self, values, how: str):
        total = (values * self.mask).sum(1)
        return total if how == "sum" else total / self.count

    def lane_rewards(self, i):
        return torch.from_numpy(self.rewards[i, :self.lengths[i]].copy())

    def padded(self, per_lane):
        """(B, T) from a list of length-L_i tensors, zeros after each."""
        out = torch.zeros(self.rewards.shape, dtype=torch.float32)
        for i, values in enumerate(per_lane):
            out[i, :len(values)] = values
        return out

    def monte_carlo(self, gamma, normalise_returns):
        return self.padded([monte_carlo_targets(self.lane_rewards(i), gamma, normalise_returns)
                            for i in range(len(self.lengths))])


class BatchedOptimizer:
    """The agents' optimiser (torch Adam, Keras's Adam or SGD) on stacked parameters: one step count per lane
    (every update steps every parameter of a lane), torch's multi-tensor (`_foreach`) ops across parameters."""

    def __init__(self, stack, agent):
        optimizer = agent.optimizer
        self.kind = "keras" if isinstance(optimizer, KerasAdam) else "sgd" \
            if isinstance(optimizer, torch.optim.SGD) else "adam"
        names = {id(p): name for name, p in agent.named_parameters()}
        self.entries = [(names[id(p)], group) for group in optimizer.param_groups for p in group["params"]]
        self.stack = stack
        self.steps = np.zeros(len(stack))
        self.state = {}
        if self.kind != "sgd":
            for name, _ in self.entries:
                p = stack.params[name].detach()
                self.state[name] = {"exp_avg": torch.zeros_like(p), "exp_avg_sq": torch.zeros_like(p)}

    def select(self, keep, stack):
        self.stack = stack
        self.steps = self.steps[keep]
        for state in self.state.values():
            for key in ("exp_avg", "exp_avg_sq"):
                state[key] = state[key][keep].clone()

    def lane_state(self, i) -> dict:
        return {"step": float(self.steps[i]), **{name: {key: value[i].clone() for key, value in s.items()}
                                                 for name, s in self.state.items()}}

    def load_lane(self, i, saved: dict):
        self.steps[i] = saved["step"]
        for name, s in self.state.items():
            for key in ("exp_avg", "exp_avg_sq"):
                s[key][i] = saved[name][key]

    @torch.no_grad()
    def step(self):
        entries = [(self.stack.params[name], name, group) for name, group in self.entries
                   if self.stack.params[name].grad is not None]
        if not entries:
            return
        params = [p for p, _, _ in entries]
        grads = [p.grad for p in params]
        if self.kind == "sgd":
            for p, _, group in entries:
                p.sub_(group["lr"] * p.grad)
            return
        beta1, beta2 = entries[0][2]["betas"]
        self.steps += 1
        t = self.steps
        ms = [self.state[name]["exp_avg"] for _, name, _ in entries]
        vs = [self.state[name]["exp_avg_sq"] for _, name, _ in entries]
        shape = lambda p: (-1,) + (1,) * (p.dim() - 1)
        sizes = {}
        for _, _, group in entries:  # the per-lane scalars, once per parameter group
            if id(group) not in sizes:
                if self.kind == "keras":  # pgmj.agents.keras.KerasAdam
                    sizes[id(group)] = (torch.from_numpy(group["lr"] * np.sqrt(1 - beta2 ** t) / (1 - beta1 ** t))
                                        .float(), None)
                else:  # torch.optim.Adam's single-tensor update
                    sizes[id(group)] = (torch.from_numpy(group["lr"] / (1 - beta1 ** t)).float(),
                                        torch.from_numpy(np.sqrt(1 - beta2 ** t)).float())
        if self.kind == "keras":
            torch._foreach_mul_(ms, beta1)
            torch._foreach_add_(ms, grads, alpha=1 - beta1)
        else:
            torch._foreach_lerp_(ms, grads, 1 - beta1)
        torch._foreach_mul_(vs, beta2)
        torch._foreach_addcmul_(vs, grads, grads, value=1 - beta2)
        denominators = torch._foreach_sqrt(vs)
        if self.kind == "adam":
            torch._foreach_div_(denominators, [sizes[id(g)][1].view(shape(p)) for p, _, g in entries])
        torch._foreach_add_(denominators, [group["eps"] for _, _, group in entries])
        updates = torch._foreach_mul(ms, [sizes[id(g)][0].view(shape(p)) for p, _, g in entries])
        torch._foreach_div_(updates, denominators)
        torch._foreach_sub_(params, updates)


class Learner:
    """The shared mechanics: policy terms on stacked weights, one backward, clipping, the step."""

    # Monte-Carlo segments are whole episodes, padded to the step limit; lanes are updated in buckets of
    # padded length 2^k ≥ their own length (each lane's bucket depends on its episode only), not all at T.
    MIN_BUCKET = 32

    def __init__(self, stack, agent):
        self.config = agent.config
        self.agent = agent
        self.stack = stack
        self.params, self.lanes = stack.params, list(range(len(stack)))
        self.bucketed = agent.update_every == 0
        self.optimizer = BatchedOptimizer(stack, agent) if agent.optimizer is not None else None
        if hasattr(agent, "head"):
            self.trunk, self.prefix = actor_trunk(agent)
            self.discrete = isinstance(agent.head, CategoricalHead)
        else:
            self.discrete = True

    def select(self, keep, stack):
        self.stack = stack
        self.params, self.lanes = stack.params, list(range(len(stack)))
        if self.optimizer is not None:
            self.optimizer.select(keep, stack)

    def policy_terms(self, observations, actions):
        """(log π(a|s), H[π(·|s)]), each (B, T)."""
        params = self.params
        features = forward(self.trunk, self.prefix, observations, params)
        if self.discrete:
            log_probs = torch.log_softmax(linear(features, params["head.logits.weight"], params["head.logits.bias"]), -1)
            return log_probs.gather(-1, actions.unsqueeze(-1)).squeeze(-1), -(log_probs.exp() * log_probs).sum(-1)
        mean = linear(features, params["head.mean.weight"], params["head.mean.bias"])
        log_std = params["head.log_std"].unsqueeze(1)
        log_prob = (-((actions - mean) ** 2) / (2 * (2 * log_std).exp()) - log_std - LOG_SQRT_2PI).sum(-1)
        return log_prob, (0.5 + LOG_SQRT_2PI + log_std).sum(-1).expand_as(log_prob)

    def update(self, segments) -> list[dict]:
        """One step for every lane on its segment; each lane's {loss name: value}."""
        if not self.bucketed:
            loss, terms = self.loss(segments)
            self.descend(loss)
            return terms
        for p in self.stack.params.values():
            p.grad = None
        terms = [None] * len(segments.lengths)
        limit = segments.rewards.shape[1]
        buckets = np.minimum(limit, np.maximum(self.MIN_BUCKET, 2 ** np.ceil(np.log2(segments.lengths)))).astype(int)
        for steps in np.unique(buckets):
            lanes = np.flatnonzero(buckets == steps)
            self.params = {name: p[torch.from_numpy(lanes)] for name, p in self.stack.params.items()}
            self.lanes = lanes.tolist()
            loss, bucket_terms = self.loss(segments.subset(lanes, int(steps)))
            loss.sum().backward()  # each lane's rows get its gradient exactly once (others add exact zeros)
            for lane, lane_terms in zip(lanes, bucket_terms):
                terms[lane] = lane_terms
        self.params, self.lanes = self.stack.params, list(range(len(self.stack)))
        self.descend(None)
        return terms

    def descend(self, loss):
        """Backward (unless `loss` is None: the gradients are in place), clip lane by lane, step."""
        params = self.stack.params
        if loss is not None:
            for p in params.values():
                p.grad = None
            loss.sum().backward()
        max_norm = getattr(self.config, "max_grad_norm", 0.0)
        if max_norm > 0:  # torch.nn.utils.clip_grad_norm_, lane by lane
            grads = [p.grad for p in params.values() if p.grad is not None]
            total = torch.cat([g.flatten(1) for g in grads], 1).norm(dim=1)
            coefficient = (max_norm / (total + 1e-6)).clamp(max=1.0)
            for g in grads:
                g.mul_(coefficient.view((-1,) + (1,) * (g.dim() - 1)))
        self.optimizer.step()

    @staticmethod
    def terms(segments, policy_loss, value_loss, entropy) -> list[dict]:
        entropies = segments.reduce(entropy.detach(), "mean").tolist()
        return [{"policy_loss": p, "value_loss": v, "entropy": h}
                for p, v, h in zip(policy_loss.detach().tolist(), value_loss.detach().tolist(), entropies)]

    def gae(self, segments, values):
        """Per lane: (advantages, critic targets), padded; `values` (B, T) detached.

        `pgmj.agents.returns.gae_advantages` for every lane at once: the float32 δ_t, then one
        `scipy.signal.lfilter` pass over each lane's reversed δ (rows are filtered independently)."""
        config = self.config
        with torch.no_grad():
            bootstrap = self.values(segments.next_observations.unsqueeze(1))[:, 0]
        bootstrap = torch.where(torch.from_numpy(segments.last_discounts > 0), bootstrap, torch.zeros(()))
        lanes, lengths = np.arange(len(segments.lengths)), segments.lengths
        next_values = torch.cat([values[:, 1:], torch.zeros(len(lanes), 1)], 1)
        next_values[lanes, lengths - 1] = bootstrap
        deltas = (torch.from_numpy(segments.rewards) + config.gamma * next_values - values).numpy().astype(np.float64)
        reverse = np.maximum(lengths[:, None] - 1 - np.arange(deltas.shape[1])[None, :], 0)
        summed = scipy.signal.lfilter([1.0], [1.0, -config.gamma * config.gae_lambda],
                                      np.take_along_axis(deltas, reverse, 1), axis=1)
        advantages = torch.from_numpy(np.take_along_axis(summed, reverse, 1)).float() * segments.mask
        targets = advantages + values
        if config.normalise_advantages:
            advantages = segments.padded([normalise(a[:n]) for a, n in zip(advantages, segments.lengths)])
        return advantages, targets

    def critic_loss(self, segments, values, targets):
        config = self.config
        per_step = F.huber_loss(values, targets, reduction="none", delta=1.0) if config.critic_loss == "huber" \
            else (values - targets) ** 2
        return segments.reduce(per_step, config.loss_reduction)


class ReinforceLearner(Learner):
    def loss(self, segments):
        config = self.config
        returns = segments.monte_carlo(config.gamma, config.normalise_returns)
        log_probs, entropy = self.policy_terms(segments.observations, segments.actions)
        value_loss = torch.zeros(len(segments.lengths))
        if config.baseline == "value":
            values = forward(self.agent.critic, "critic.", segments.observations, self.params).squeeze(-1)
            value_loss = segments.reduce((returns - values) ** 2, config.loss_reduction)
            advantages = returns - values.detach()
        elif config.baseline == "running":
            advantages = returns - torch.stack([self.stack.agents[i].running_baseline for i in self.lanes]).unsqueeze(1)
        else:
            advantages = returns
        policy_loss = -segments.reduce(log_probs * advantages, config.loss_reduction)
        loss = policy_loss - config.entropy_coef * segments.reduce(entropy, config.loss_reduction) \
            + config.value_coef * value_loss
        if config.baseline == "running":
            for k, i in enumerate(self.lanes):
                raw = monte_carlo_targets(segments.lane_rewards(k), config.gamma, normalise=False)
                self.stack.agents[i].running_baseline.mul_(RUNNING_BASELINE_DECAY).add_(
                    (1 - RUNNING_BASELINE_DECAY) * raw.mean())
        return loss, self.terms(segments, policy_loss, value_loss, entropy)


class ActorCriticLearner(Learner):
    def values(self, observations):
        agent = self.agent
        prefix = "actor_trunk." if agent.config.shared_trunk else "critic_trunk."
        features = forward(agent.critic_trunk, prefix, observations, self.params)
        return linear(features, self.params["value.weight"], self.params["value.bias"]).squeeze(-1)

    def loss(self, segments):
        config = self.config
        log_probs, entropy = self.policy_terms(segments.observations, segments.actions)
        values = self.values(segments.observations)
        if config.advantage == "mc":
            targets = segments.monte_carlo(config.gamma, config.normalise_returns)
            advantages = targets - (values if config.value_in_actor_loss else values.detach())
        else:
            advantages, targets = self.gae(segments, values.detach())
        policy_loss = -segments.reduce(log_probs * advantages, config.loss_reduction)
        value_loss = self.critic_loss(segments, values, targets)
        loss = policy_loss + config.value_coef * value_loss - config.entropy_coef * segments.reduce(
            entropy, config.loss_reduction)
        return loss, self.terms(segments, policy_loss, value_loss, entropy)


class PPOLearner(ActorCriticLearner):
    def values(self, observations):
        features = forward(self.agent.critic_trunk, "critic_trunk.", observations, self.params)
        return linear(features, self.params["value.weight"], self.params["value.bias"]).squeeze(-1)

    def update(self, segments):
        config = self.config
        with torch.no_grad():
            advantages, targets = self.gae(segments, self.values(segments.observations))
            old_log_probs, _ = self.policy_terms(segments.observations, segments.actions)
        for _ in range(config.epochs):
            log_probs, entropy = self.policy_terms(segments.observations, segments.actions)
            ratio = (log_probs - old_log_probs).clamp(max=LOG_RATIO_MAX).exp()
            surrogate = torch.min(ratio * advantages,
                                  ratio.clamp(1 - config.clip_ratio, 1 + config.clip_ratio) * advantages)
            policy_loss = -segments.reduce(surrogate, config.loss_reduction)
            value_loss = self.critic_loss(segments, self.values(segments.observations), targets)
            loss = policy_loss + config.value_coef * value_loss - config.entropy_coef * segments.reduce(
                entropy, config.loss_reduction)
            self.descend(loss)
        return self.terms(segments, policy_loss, value_loss, entropy)


class LinearLearner(Learner):
    def update(self, segments):
        if not self.agent.as_written:
            return super().update(segments)
        for i, agent in enumerate(self.stack.agents):  # `LinearReinforce._update_as_written`, lane by lane
            n = segments.lengths[i]
            theta = agent.theta.detach().numpy()  # shares memory with the stacked weights
            states = segments.observations[i, :n].numpy().astype(np.float64)
            next_observations = np.vstack([states[1:], segments.next_observations[i].numpy().astype(np.float64)[None]])
            pis = np.array([sigmoid_policy(theta, state) for state in states])
            terms = (self.config.lr * (1 - pis))[:, None] * -next_observations * segments.rewards[i, :n, None].astype(
                np.float64)
            # the listing's `theta += term` step by step is a running sum: cumulative, in the same order
            theta[:] = np.cumsum(np.vstack([theta[None], terms]), axis=0)[-1]
        return [{} for _ in self.stack.agents]

    def loss(self, segments):
        config = self.config
        returns = segments.monte_carlo(config.gamma, config.normalise_returns)
        theta = self.params["theta"]
        logits = (segments.observations.to(theta.dtype) * theta.unsqueeze(1)).sum(-1)  # as nets.linear, one output
        actions = segments.actions.to(logits.dtype)
        log_probs = -F.binary_cross_entropy_with_logits(logits, actions, reduction="none")
        entropy = F.binary_cross_entropy_with_logits(logits, torch.sigmoid(logits), reduction="none")
        policy_loss = -segments.reduce(log_probs * returns, "sum")
        entropies = segments.reduce(entropy.detach(), "mean").tolist()
        return policy_loss, [{"policy_loss": p, "entropy": h} for p, h in zip(policy_loss.detach().tolist(), entropies)]


def make_learner(stack, agent) -> Learner:
    kind = {"reinforce": ReinforceLearner, "actor-critic": ActorCriticLearner, "ppo": PPOLearner,
            "linear-reinforce": LinearLearner}.get(agent.name)
    if kind is None:
        raise ValueError(f"lockstep has no batched update for {agent.name!r}; use --sequential")
    return kind(stack, agent)
