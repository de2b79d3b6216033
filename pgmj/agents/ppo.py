"""Proximal policy optimisation (Schulman et al. 2017), clipped surrogate, one worker a seed.

Separate actor and critic networks. Every `update_every` steps (and at each
episode's end) the segment's GAE(λ) advantages and λ-return targets are
computed once with the networks as they are,

    δ_t = r_{t+1} + γ V(s_{t+1}) − V(s_t),  A_t = δ_t + γλ A_{t+1}   (V(s_T) = 0 only when
    R_t = A_t + V_old(s_t)                                          terminated)

then `epochs` passes over the segment, each in `minibatches` random parts (one Adam step a part), descend

    −Σ_t min(ρ_t A_t, clip(ρ_t, 1 − ε, 1 + ε) A_t) + c_V Σ_t (V(s_t) − R_t)² − c_H Σ_t H[π(·|s_t)],
    ρ_t = π(a_t|s_t) / π_old(a_t|s_t).

This was pgmj's `actor-critic:tuned` until issue 10; with epochs = 1 it is A2C. The preset ``race`` is
CleanRL's ``ppo_continuous_action.py`` (Huang et al. 2022, "The 37 implementation details of PPO") as
Config fields, each off in ``default``:

| field                    | CleanRL's                 | here                                                       |
|--------------------------|---------------------------|------------------------------------------------------------|
| `rollout_steps`          | num_steps                 | a seed learns once it holds this many steps an env, across episodes: N·`rollout_steps` over its N envs (`pgmj train --envs N`; CleanRL's batch, num_envs·num_steps), GAE along each env's own trajectory (`pgmj.agents.rollouts`: the loop cuts a segment at each episode's end) |
| `minibatches`, `epochs`  | num_minibatches, update_epochs | each seed's own steps (all N envs') permuted by its own generator and cut into `minibatches` parts |
| `normalise_observations` | NormalizeObservation + clip ±10 | running mean and variance (Chan's parallel update, count from 1e-4) of the seed's observations, one set over its N envs; s ← clip((s − μ)/√(σ² + 1e-8), ±10) in acting and in the loss |
| `normalise_rewards`      | NormalizeReward + clip ±10 | r ← clip(r/√(Var[G] + 1e-8), ±10), G ← γG + r the running discounted return, one an env (0 at each episode's start), its variance one a seed, updated a step at a time (at N > 1 with the live envs' G of each step as one batch) |
| `clip_value_loss`        | clip_vloss                | max((V − R)², (V_old + clip(V − V_old, ±ε) − R)²)          |
| `lr_anneal_steps`        | anneal_lr                 | both learning rates × max(0, 1 − n/`lr_anneal_steps`), n the seed's env steps before the update, over all its envs |
| `init`                   | layer_init                | orthogonal weights (gain √2, the policy's mean 0.01, the value 1), zero biases |

Two differences, for exactness: the observation statistics that act during a rollout are the ones that the
update then uses (frozen within a rollout; updated with its observations after its update, as Brax's PPO
does once a batch), so the update is on-policy and a seed's acting and learning read one set of
statistics; and a rollout holds at least `rollout_steps` steps (the loop's segments end at `update_every`
steps or an episode's end; the one that completes the rollout is taken whole), so the parts are of about
rollout/`minibatches` steps. A seed of a batch that is still gathering is left exactly as it was by the
batch's optimiser steps (`left_as_they_were`). With N envs a seed the rollout is the seed's, over its N envs
(`pgmj.agents.rollouts`), and its update's losses go to each of its envs' episodes under way; the buffers that
follow N (G, the pending steps) are shaped by `PPO.fit_envs` when the run builds the agent, a state_dict of
any N loads, and a loaded agent's envs start new episodes (a resumed run starts them afresh). All statistics, the step count and the minibatch generator's key are buffers of the agent: they
are in its ``state_dict`` (so in the checkpoint and policy.pt), restored exactly on resume, stacked over the
seeds (`pgmj.agents.stacked.Stack`) like the weights, and every update of them is seed by seed.

Each update also reports CleanRL's diagnostics, from the last minibatch of the last epoch: approx_kl
(E[(ρ − 1) − log ρ]), clip_fraction (the share of |ρ − 1| > ε), and explained_variance of the critic on the
segment, 1 − Var[R − V_old]/Var[R] (0 where Var[R] = 0, e.g. a one-step segment, so that every metric is
finite).

One guard: log ρ_t is clamped at `LOG_RATIO_MAX` before the exp. In float32 exp overflows past
88.7, and a Gaussian policy's log-ratio can pass that within one segment's epochs when its mean
moves several σ for an outlying step (measured: 103 on `cartpole/balance_continuous`, seed 2, at
episode 701, whose next update made every weight NaN). A clamped step's surrogate keeps its value
but passes no gradient, as a clipped one does.
"""

LOG_RATIO_MAX = 20.0  # ρ ≤ 4.9e8: finite in float32 times any advantage the critic can produce

import contextlib
import dataclasses
import math

import numpy as np
import torch
from torch import nn

from pgmj.agents.actor_critic import ActorCritic
from pgmj.agents.hyper import HyperParameters, hp
from pgmj.agents.keras import adam
from pgmj.agents.policies import ACTIVATIONS, make_head, mlp
from pgmj.agents.seeds import EnvRows, SeedAgent, Segments, seed_terms
from pgmj.agents.rollouts import (STATISTICS_COUNT, Minibatch, Pending, envs_of, gae, gather, minibatch_parts,
                                  normalised_advantages, restart_episodes, saved_envs, scale_rewards, shape_for_envs,
                                  update_observation_statistics)
from pgmj.agents.stacked import normalised_observations, own_params


@dataclasses.dataclass
class Config(HyperParameters):
    hidden: int = hp(64, "units in each hidden layer (actor and critic)")
    layers: int = hp(1, "hidden layers")
    activation: str = hp("tanh", "hidden activation", choices=("relu", "tanh"))
    init: str = hp("torch", "torch: nn.Linear's default; orthogonal: CleanRL's layer_init", choices=("torch", "orthogonal"))
    initial_std: float = hp(0.5, "the Gaussian policy's initial σ in the normalised action space [−1, 1]")
    lr: float = hp(3e-3, "the actor's Adam learning rate")
    critic_lr: float = hp(1e-2, "the critic's Adam learning rate")
    adam_eps: float = hp(1e-8, "Adam's ε")
    lr_anneal_steps: int = hp(0, "anneal both learning rates linearly to 0 over this many env steps (0: constant)",
                              bounds="non-negative")
    gamma: float = hp(0.99, "discount γ", bounds="unit")
    gae_lambda: float = hp(0.95, "GAE λ", bounds="unit")
    update_every: int = hp(20, "steps per update (and one at each episode's end)")
    rollout_steps: int = hp(0, "steps a seed gathers an env, across episodes, before it learns from them all (N "
                               "envs: N times as many; 0: it learns from each round's segments)", bounds="non-negative")
    epochs: int = hp(4, "passes over each segment (or rollout)")
    minibatches: int = hp(1, "Adam steps a pass: the steps cut at random into this many parts")
    clip_ratio: float = hp(0.2, "ε of clip(ρ, 1 − ε, 1 + ε)", bounds="non-negative")
    clip_value_loss: bool = hp(False, "clip V's change to ±ε around V_old and take the larger squared error")
    normalise_advantages: bool = hp(False, "normalise each segment's advantages")
    normalise_observations: bool = hp(False, "normalise observations by their running mean and std, clipped at ±10")
    normalise_rewards: bool = hp(False, "scale rewards by the running std of the discounted return, clipped at ±10")
    critic_loss: str = hp("mse", "per-step critic loss: mse or huber (δ = 1)", choices=("mse", "huber"))
    loss_reduction: str = hp("mean", "sum or mean the per-step terms", choices=("sum", "mean"))
    value_coef: float = hp(1.0, "weight of the critic loss", bounds="non-negative")
    entropy_coef: float = hp(0.0, "weight of the entropy bonus", bounds="non-negative")
    max_grad_norm: float = hp(0.5, "clip the gradient's norm (0: no clipping)", bounds="non-negative")

    def check(self):
        if self.minibatches > self.update_every:
            raise ValueError(f"--minibatches {self.minibatches} is more than the {self.update_every} steps of a "
                             f"segment (--update-every)")
        if self.clip_value_loss and self.critic_loss != "mse":
            raise ValueError("--clip-value-loss clips a squared error: it needs --critic-loss mse")


PRESETS = {
    "default": Config(),
    # ppo_continuous_action.py's defaults (its MuJoCo settings: 1 env, 2048 steps, 32 minibatches, 10 epochs,
    # lr 3e-4 annealed, ent 0, vf 0.5 on ½·(V − R)², so c_V 0.25 here) with two 64-unit tanh layers; the
    # annealing spans 2M steps, the race's budget (issue 30). γ 0.995, not 0.99: measured on seed 0, γ 0.99 never
    # met the laps criterion in 1.82M steps (34% of its last 100 races finished) and its greedy policy lapped 2
    # of the 4 held-out tracks at 1.27M; γ 0.995 met it at 265k steps and laps all 4 from each of 3 starts.
    "race": Config(hidden=64, layers=2, activation="tanh", init="orthogonal", initial_std=1.0, lr=3e-4,
                   critic_lr=3e-4, adam_eps=1e-5, lr_anneal_steps=2_000_000, gamma=0.995, gae_lambda=0.95,
                   update_every=2048, rollout_steps=2048, epochs=10, minibatches=32, clip_ratio=0.2, clip_value_loss=True,
                   normalise_advantages=True, normalise_observations=True, normalise_rewards=True,
                   critic_loss="mse", loss_reduction="mean", value_coef=0.25, entropy_coef=0.0, max_grad_norm=0.5),
}
DEFAULT_PRESET = "default"


class PPO(SeedAgent):
    name = "ppo"
    Config, PRESETS, DEFAULT_PRESET = Config, PRESETS, DEFAULT_PRESET
    LOSS_NAMES = ("policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction", "explained_variance")

    def __init__(self, config: Config, observation_size: int, action_spec):
        super().__init__()
        self.config = config
        self.update_every = config.update_every
        activation = ACTIVATIONS[config.activation]
        self.actor_trunk = mlp(observation_size, config.hidden, config.layers, activation)
        self.head = make_head(config.hidden, action_spec, config.initial_std)
        self.value = nn.Linear(config.hidden, 1)
        self.critic_trunk, self.critic_prefix = mlp(observation_size, config.hidden, config.layers, activation), \
            "critic_trunk."
        if config.init == "orthogonal":
            self.orthogonal_init()
        actor = list(self.actor_trunk.parameters()) + list(self.head.parameters())
        critic = list(self.critic_trunk.parameters()) + list(self.value.parameters())
        self.optimizer = adam([{"params": actor, "lr": config.lr}, {"params": critic, "lr": config.critic_lr}],
                              "torch", config.lr, config.adam_eps)
        # Buffers only where a feature needs them: the default preset's state_dict is what it has always been.
        double = dict(dtype=torch.float64)
        if config.normalise_observations:
            self.register_buffer("obs_mean", torch.zeros(observation_size, **double))
            self.register_buffer("obs_var", torch.ones(observation_size, **double))
            self.register_buffer("obs_count", torch.tensor(STATISTICS_COUNT, **double))
        if config.normalise_rewards:
            self.register_buffer("return_running", torch.zeros((), **double))  # G of the episode under way
            self.register_buffer("return_mean", torch.zeros((), **double))
            self.register_buffer("return_var", torch.ones((), **double))
            self.register_buffer("return_count", torch.tensor(STATISTICS_COUNT, **double))
        if config.lr_anneal_steps:
            self.register_buffer("env_steps", torch.zeros((), **double))
        if config.rollout_steps:
            discrete = self.head.discrete
            Pending.register(self, config.rollout_steps, observation_size, () if discrete else (self.head.mean.out_features,),
                             discrete)
        if config.minibatches > 1:  # drawn last, from torch's seeded generator: the weights are those without it
            self.register_buffer("minibatch_key", torch.randint(0, 2**62, (), dtype=torch.int64))
            self.register_buffer("updates", torch.zeros((), dtype=torch.int64))

    def fit_envs(self, envs: int):
        """Shape the buffers that follow N for `envs` envs a seed (`pgmj.agents.rollouts.shape_for_envs`);
        `pgmj.training.run_files.build_run` does, before the agent is loaded or stacked."""
        shape_for_envs(self, envs)

    def _load_from_state_dict(self, state_dict, prefix, *args):
        """A state_dict written at any N (a checkpoint, a policy.pt) loads: the buffers are shaped for the saved N
        first; loaded, the agent's envs start new episodes (`pgmj.agents.rollouts.restart_episodes`)."""
        envs = saved_envs(self.config, state_dict, prefix)
        if envs and envs != envs_of(self):  # else the loader judges the shapes as they are
            shape_for_envs(self, envs)
        errors = args[-1]
        before = len(errors)
        super()._load_from_state_dict(state_dict, prefix, *args)
        if len(errors) == before:
            restart_episodes(self)

    @torch.no_grad()
    def orthogonal_init(self):
        """CleanRL's layer_init: orthogonal weights, gain √2 in the trunks, 0.01 for the policy's output, 1 for
        the value's; zero biases."""
        output = self.head.logits if self.head.discrete else self.head.mean
        layers = [(m, math.sqrt(2)) for trunk in (self.actor_trunk, self.critic_trunk) for m in trunk
                  if isinstance(m, nn.Linear)] + [(output, 0.01), (self.value, 1.0)]
        for layer, gain in layers:
            nn.init.orthogonal_(layer.weight, gain)
            nn.init.zeros_(layer.bias)

    values = ActorCritic.values
    critic_loss = ActorCritic.critic_loss
    gae = ActorCritic.gae

    @torch.no_grad()
    def batch_targets(self, params, segments):
        """(advantages, critic targets, old log-probabilities, old values), (B, T) each, fixed for the segment's
        epochs."""
        old_values = self.values(params, segments.observations)
        advantages, targets = self.gae(params, segments, old_values)
        old_log_probs, _ = self.policy_terms(params, segments)
        return advantages, targets, old_log_probs, old_values

    def targets(self, batch):
        """`batch_targets` on one seed's `Batch`: (advantages, targets, old log-probabilities), each (T,)."""
        return tuple(value[0] for value in self.batch_targets(own_params(self), Segments.of(batch))[:3])

    def batch_loss(self, params, segments, agents, advantages, targets, old_log_probs, old_values=None):
        config = self.config
        log_probs, entropy = self.policy_terms(params, segments)
        log_ratio = (log_probs - old_log_probs).clamp(max=LOG_RATIO_MAX)
        ratio = log_ratio.exp()
        surrogate = torch.min(ratio * advantages, ratio.clamp(1 - config.clip_ratio, 1 + config.clip_ratio) * advantages)
        policy_loss = -segments.reduce(surrogate, config.loss_reduction)
        values = self.values(params, segments.observations)
        if config.clip_value_loss:
            clipped = old_values + (values - old_values).clamp(-config.clip_ratio, config.clip_ratio)
            value_loss = segments.reduce(torch.max((values - targets) ** 2, (clipped - targets) ** 2),
                                         config.loss_reduction)
        else:
            value_loss = self.critic_loss(segments, values, targets)
        loss = policy_loss + config.value_coef * value_loss - config.entropy_coef * segments.reduce(
            entropy, config.loss_reduction)
        terms = seed_terms(segments, policy_loss, value_loss, entropy)
        with torch.no_grad():  # CleanRL's diagnostics, over each seed's own steps (the clamped ρ: finite)
            approx_kl = segments.reduce((ratio - 1) - log_ratio, "mean").tolist()
            clipped_share = segments.reduce(((ratio - 1).abs() > config.clip_ratio).to(ratio.dtype), "mean").tolist()
        for seed, kl, share in zip(terms, approx_kl, clipped_share):
            seed["approx_kl"], seed["clip_fraction"] = kl, share
        return loss, terms

    def batch_update(self, seeds, segments):
        config = self.config
        if config.rollout_steps or config.minibatches > 1 or config.normalise_observations or config.normalise_rewards:
            return self.rollout_update(seeds, segments)
        fixed = self.batch_targets(seeds.params, segments)
        own = own_seeds(seeds)
        self.anneal(own, np.ones(len(own), bool))
        for _ in range(config.epochs):
            loss, terms = self.batch_loss(seeds.params, segments, seeds.agents, *fixed)
            seeds.descend(loss)
        for seed, explained in zip(terms, explained_variance(segments.mask.numpy() > 0, fixed[1], fixed[3])):
            seed["explained_variance"] = explained
        if config.lr_anneal_steps:  # a seed's env steps: over its N envs' rows
            steps = segments.lengths.astype(np.float64).reshape(len(own), -1).sum(1)
            own.stack.buffers["env_steps"].add_(torch.from_numpy(steps))
        return terms

    def anneal(self, seeds, ready):
        """Both learning rates × max(0, 1 − n/`lr_anneal_steps`), n each seed's env steps so far (over its N
        envs), one a seed of `seeds` (`Seeds`; `pgmj.agents.optim.Optimizer` takes an array)."""
        if not self.config.lr_anneal_steps:
            return
        fraction = np.maximum(0.0, 1.0 - seeds.stack.buffers["env_steps"].numpy() / self.config.lr_anneal_steps)
        for group, base in zip(seeds.optimizer.param_groups, (self.config.lr, self.config.critic_lr)):
            group["lr"] = base * fraction

    def rollout_update(self, seeds, segments):
        """The update on each ready seed's `pgmj.agents.rollouts.Rollout` (its steps across episodes and across
        its N envs, normalised), `epochs` passes of `minibatches` parts; a seed still gathering keeps its
        segments and is left as it was. One dict a row of `segments`: each of a seed's N rows gets its update's."""
        envs = getattr(segments, "envs", 1)
        seeds = own_seeds(seeds)  # one row a seed: the rollout is the seed's, over its N envs
        if envs_of(self) not in (None, envs):
            raise ValueError(f"this ppo's buffers are shaped for {envs_of(self)} envs a seed, and its segments "
                             f"come from {envs}: call fit_envs({envs}) before the agents are stacked")
        config, buffers, params = self.config, seeds.stack.buffers, seeds.params
        # the config's and N's, never the batch's: held < N·rollout_steps, plus a round's N segments
        length = envs * config.update_every + max(envs * config.rollout_steps - 1, 0)
        rollout = gather(buffers, segments, envs * config.rollout_steps, length, envs)
        if not rollout.ready.any():
            return [{} for _ in range(len(segments))]
        raw_observations = rollout.observations
        if config.normalise_rewards:
            rollout.rewards = torch.from_numpy(scale_rewards(buffers, rollout, config.gamma)).float()
        if config.normalise_observations:
            mean, var = buffers["obs_mean"].numpy()[:, None], buffers["obs_var"].numpy()[:, None]
            rollout.observations = torch.from_numpy(normalised_observations(raw_observations.numpy(), mean, var))
            rollout.next_observations = torch.from_numpy(
                normalised_observations(rollout.next_observations.numpy(), mean, var))
        mask = rollout.mask.numpy() > 0
        with torch.no_grad():
            old_values = self.values(params, rollout.observations)
            bootstraps = self.values(params, rollout.next_observations)
            advantages, targets = gae(rollout, old_values.numpy(), bootstraps.numpy(), config.gamma,
                                               config.gae_lambda)
            if config.normalise_advantages:
                advantages = normalised_advantages(advantages, mask)
            old_log_probs, _ = self.policy_terms(params, rollout)
        fixed = (torch.from_numpy(advantages).float(), torch.from_numpy(targets).float(), old_log_probs, old_values)
        self.anneal(seeds, rollout.ready)
        with left_as_they_were(seeds, ~rollout.ready):
            for epoch in range(config.epochs):
                if config.minibatches == 1:
                    loss, terms = self.batch_loss(params, rollout, seeds.agents, *fixed)
                    seeds.descend(loss)
                    parts = [terms]
                    continue
                index, part_mask = minibatch_parts(buffers["minibatch_key"].numpy(),
                                                            buffers["updates"].numpy(), rollout.lengths, rollout.ready,
                                                            config.minibatches, epoch, length)
                parts = []
                for part in range(config.minibatches):
                    minibatch = Minibatch(rollout, fixed, index[:, part], part_mask[:, part])
                    loss, terms = self.batch_loss(params, minibatch, seeds.agents, *minibatch.fixed)
                    seeds.descend(loss)
                    parts.append([terms_ if minibatch.mask[i].any() else None for i, terms_ in enumerate(terms)])
        explained = explained_variance(mask, fixed[1], fixed[3])
        out = []
        for i in range(len(rollout)):
            seen = [part[i] for part in parts if part[i] is not None]
            if not rollout.ready[i] or not seen:
                out += [{} for _ in range(envs)]
                continue
            means = {name: float(np.mean([part_terms[name] for part_terms in seen])) for name in seen[0]}
            out += [means | {"explained_variance": explained[i]} for _ in range(envs)]
        ready = torch.from_numpy(rollout.ready)
        if config.normalise_observations:
            update_observation_statistics(buffers, raw_observations.numpy(), rollout.lengths, rollout.ready)
        if config.lr_anneal_steps:
            buffers["env_steps"].add_(torch.from_numpy(rollout.lengths.astype(np.float64)) * ready)
        if config.minibatches > 1:
            buffers["updates"].add_(ready.to(torch.int64))
        return out


def own_seeds(seeds):
    """The `Seeds` behind `seeds`: itself, or the seeds of `EnvRows` (N envs a seed seen row by row)."""
    return seeds.seeds if isinstance(seeds, EnvRows) else seeds


def explained_variance(mask, targets, old_values) -> list[float]:
    """1 − Var[R − V_old]/Var[R] over each seed's own steps (`mask` (B, T) bool; 0 where Var[R] = 0), in float64,
    row by row (a row's sums do not depend on the others)."""
    weights = mask.astype(np.float64)
    count = np.maximum(weights.sum(1), 1.0)

    def variance(x):
        mean = (x * weights).sum(1) / count
        return (((x - mean[:, None]) * weights) ** 2).sum(1) / count

    targets = targets.numpy().astype(np.float64)
    spread, residual = variance(targets), variance(targets - old_values.numpy().astype(np.float64))
    return np.where(spread > 0, 1 - residual / np.where(spread > 0, spread, 1.0), 0.0).tolist()


@contextlib.contextmanager
def left_as_they_were(seeds, idle):
    """The seeds `idle` (B,) bool come out with their weights, Adam moments and step counts as they went in (the
    optimiser steps every seed of the batch; those had no loss, but Adam's momentum would move them)."""
    if not idle.any():
        yield
        return
    rows = torch.from_numpy(np.flatnonzero(idle))
    params = list(seeds.params.values())
    moments = [tensor for p in params for tensor in seeds.optimizer.moments(p).values()]
    saved = [tensor.detach()[rows].clone() for tensor in params + moments]
    steps = seeds.optimizer.steps[idle].copy()
    yield
    with torch.no_grad():
        for tensor, values in zip(params + moments, saved):
            tensor[rows] = values
    seeds.optimizer.steps[idle] = steps
