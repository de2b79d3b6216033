"""PPO's rollouts: each seed's steps gathered across episodes, its running statistics, GAE with episode ends.

The training loop hands an agent a segment per seed at every update point (`update_every` steps, or an
episode's end). CleanRL's PPO learns from a rollout of a fixed number of steps that spans episodes, so
with ``rollout_steps`` a seed keeps its segments (`Pending`, buffers of the agent: in its state_dict, so in the
checkpoint) until it holds that many steps, and then learns from all of them at once. A `Rollout` is that
data laid flat, one row a seed, padded to a length fixed by the config (never by the other seeds: a seed's
numbers do not depend on its batch):

    observations (B, R, d), actions, rewards (B, R), mask (B, R),
    ends (B, R): the step ends a segment, whose next observation `next_observations` (B, R, d) at that step,
                 with `last_discounts` (0: terminated, no bootstrap) and `episode_over`.

GAE over a flat row, with the recursion cut at each segment's end (`gae`):

    δ_t = r_t + γ V_next(t) − V(s_t),   V_next(t) = V(s_{t+1}) inside a segment, at its end V(s') if its
    A_t = δ_t + γλ A_{t+1} [t not an end]            last discount > 0 (time limit, cut) else 0

The running statistics are Gymnasium's RunningMeanStd (`running_update`, Chan et al.'s parallel update) of
the observations, and of the discounted return G_t = γ G_{t−1} + r_t for NormalizeReward's scale
(`scale_rewards`), updated a step at a time in the order the steps were taken.
"""

import numpy as np
import torch

from pgmj.agents.returns import FLOAT32_EPS
from pgmj.agents.stacked import STATISTICS_EPS

REWARD_CLIP = 10.0  # ppo_continuous_action.py's clip of the scaled reward (of the observation: OBSERVATION_CLIP)
STATISTICS_COUNT = 1e-4  # RunningMeanStd's initial count (its mean 0, its variance 1)


def running_update(mean, var, count, batch_mean, batch_var, batch_count):
    """Chan et al.'s parallel update of a running mean and population variance, as Gymnasium's
    RunningMeanStd.update_from_moments; float64 numpy, any leading shape."""
    delta = batch_mean - mean
    total = count + batch_count
    new_mean = mean + delta * batch_count / total
    m2 = var * count + batch_var * batch_count + delta ** 2 * count * batch_count / total
    return new_mean, m2 / total, total


class Rollout:
    """Each seed's steps laid flat (see the module); `ready` (B,) bool: the seeds that learn from theirs now."""

    def __init__(self, observations, actions, rewards, mask, ends, next_observations, last_discounts, episode_over,
                 ready):
        self.observations, self.actions = torch.as_tensor(observations), torch.as_tensor(actions)
        self.rewards = torch.as_tensor(rewards)
        self.mask = torch.as_tensor(mask).to(self.rewards.dtype)
        self.ends, self.next_observations = np.asarray(ends), torch.as_tensor(next_observations)
        self.last_discounts, self.episode_over = np.asarray(last_discounts), np.asarray(episode_over)
        self.ready = np.asarray(ready)
        self.lengths = self.mask.sum(1).numpy().astype(np.int64)
        self.count = self.mask.sum(1).clamp(min=1.0)

    def __len__(self):
        return len(self.ready)

    def reduce(self, values, how: str):
        total = (values * self.mask).sum(1)
        return total if how == "sum" else total / self.count


class Pending:
    """The steps a seed holds until its rollout is complete: fixed-size buffers registered on `agent`
    (`capacity` steps), so that they are stacked over seeds and saved with the weights."""

    NAMES = ("pending_observations", "pending_actions", "pending_rewards", "pending_ends", "pending_next_observations",
             "pending_last_discounts", "pending_episode_over", "pending_count")

    @staticmethod
    def register(agent, capacity: int, observation_size: int, action_shape: tuple, discrete: bool):
        agent.register_buffer("pending_observations", torch.zeros(capacity, observation_size))
        agent.register_buffer("pending_actions", torch.zeros((capacity,) + action_shape,
                                                             dtype=torch.int64 if discrete else torch.float32))
        agent.register_buffer("pending_rewards", torch.zeros(capacity))
        agent.register_buffer("pending_ends", torch.zeros(capacity, dtype=torch.bool))
        agent.register_buffer("pending_next_observations", torch.zeros(capacity, observation_size))
        agent.register_buffer("pending_last_discounts", torch.zeros(capacity, dtype=torch.float64))
        agent.register_buffer("pending_episode_over", torch.zeros(capacity, dtype=torch.bool))
        agent.register_buffer("pending_count", torch.zeros((), dtype=torch.int64))


def gather(buffers: dict, segments, rollout_steps: int, length: int) -> Rollout:
    """This round's `Rollout`: each seed's pending steps (if it keeps any), then its new segment. A seed whose
    steps reach `rollout_steps` (0: every seed, every segment) is ready, and its pending steps are cleared;
    the others keep the segment. Rows are padded to `length` steps."""
    B, T = segments.rewards.shape
    size = segments.observations.shape[-1]
    observations = np.zeros((B, length, size), np.float32)
    actions = np.zeros((B, length) + tuple(segments.actions.shape[2:]), segments.actions.numpy().dtype)
    rewards = np.zeros((B, length), np.float32)
    mask, ends, over = np.zeros((B, length), bool), np.zeros((B, length), bool), np.zeros((B, length), bool)
    next_observations = np.zeros((B, length, size), np.float32)
    last_discounts = np.zeros((B, length))
    ready = np.ones(B, bool)
    seg_obs, seg_actions = segments.observations.numpy(), segments.actions.numpy()
    seg_rewards, seg_next = segments.rewards.numpy(), segments.next_observations.numpy()
    pending = {name: buffers[name].numpy() for name in Pending.NAMES} if rollout_steps else None
    for i, n in enumerate(segments.lengths):
        n, held = int(n), int(pending["pending_count"][i]) if rollout_steps else 0
        rows = [(observations, "pending_observations", seg_obs[i, :n]), (actions, "pending_actions", seg_actions[i, :n]),
                (rewards, "pending_rewards", seg_rewards[i, :n])]
        if rollout_steps and held + n < rollout_steps:  # kept for the next round
            ready[i] = False
            for _, name, values in rows:
                pending[name][i, held:held + n] = values
            pending["pending_ends"][i, held + n - 1] = True
            pending["pending_next_observations"][i, held + n - 1] = seg_next[i]
            pending["pending_last_discounts"][i, held + n - 1] = segments.last_discounts[i]
            pending["pending_episode_over"][i, held + n - 1] = segments.episode_over[i]
            pending["pending_count"][i] = held + n
            continue
        for target, name, values in rows:
            if held:
                target[i, :held] = pending[name][i, :held]
            target[i, held:held + n] = values
        if held:
            ends[i, :held] = pending["pending_ends"][i, :held]
            next_observations[i, :held] = pending["pending_next_observations"][i, :held]
            last_discounts[i, :held] = pending["pending_last_discounts"][i, :held]
            over[i, :held] = pending["pending_episode_over"][i, :held]
            for name in Pending.NAMES[3:7]:
                pending[name][i] = 0
            pending["pending_count"][i] = 0
        mask[i, :held + n], ends[i, held + n - 1] = True, True
        next_observations[i, held + n - 1] = seg_next[i]
        last_discounts[i, held + n - 1], over[i, held + n - 1] = segments.last_discounts[i], segments.episode_over[i]
    return Rollout(observations, actions, rewards, mask, ends, next_observations, last_discounts, over, ready)


def scale_rewards(buffers: dict, rollout: Rollout, gamma: float) -> np.ndarray:
    """r_t / √(Var[G] + ε), clipped at ±`REWARD_CLIP`, G_t = γ G_{t−1} + r_t updated and taken in (count 1)
    before its step's reward is scaled, back to 0 after each episode's end; the ready seeds' buffers advanced."""
    rewards = rollout.rewards.numpy().astype(np.float64)
    running, mean = buffers["return_running"].numpy(), buffers["return_mean"].numpy()
    var, count = buffers["return_var"].numpy(), buffers["return_count"].numpy()
    scaled = np.zeros_like(rewards)
    for t in range(rewards.shape[1]):
        live = rollout.ready & (t < rollout.lengths)
        if not live.any():
            break
        running[live] = running[live] * gamma + rewards[live, t]
        mean[live], var[live], count[live] = running_update(mean[live], var[live], count[live], running[live], 0.0, 1.0)
        scaled[live, t] = np.clip(rewards[live, t] / np.sqrt(var[live] + STATISTICS_EPS), -REWARD_CLIP, REWARD_CLIP)
        running[live & rollout.episode_over[:, t]] = 0.0
    return scaled


def update_observation_statistics(buffers: dict, observations: np.ndarray, lengths, ready):
    """The ready seeds' running observation mean and variance take in their rollouts' (raw) observations."""
    mean, var, count = buffers["obs_mean"].numpy(), buffers["obs_var"].numpy(), buffers["obs_count"].numpy()
    for i in np.flatnonzero(ready):
        seen = observations[i, :lengths[i]].astype(np.float64)
        mean[i], var[i], count[i] = running_update(mean[i], var[i], count[i], seen.mean(0), seen.var(0), len(seen))


def gae(rollout: Rollout, values: np.ndarray, bootstraps: np.ndarray, gamma: float, lam: float):
    """(advantages, critic targets A + V), (B, R) float64, over each seed's flat row (see the module); `values`
    V(s_t) and `bootstraps` V(s') at segment ends, (B, R)."""
    rewards = rollout.rewards.numpy().astype(np.float64)
    values = values.astype(np.float64)
    boot = np.where(rollout.last_discounts > 0, bootstraps.astype(np.float64), 0.0)
    next_values = np.where(rollout.ends, boot, np.concatenate([values[:, 1:], np.zeros((len(values), 1))], 1))
    deltas = (rewards + gamma * next_values - values) * rollout.mask.numpy()
    advantages = np.zeros_like(deltas)
    carry = np.zeros(len(values))
    for t in range(deltas.shape[1] - 1, -1, -1):
        carry = deltas[:, t] + gamma * lam * carry * ~rollout.ends[:, t]
        advantages[:, t] = carry
    return advantages, advantages + values


def normalised_advantages(advantages: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(A − mean A)/(std A + ε) over each seed's own steps (population std, float32 ε: `returns.normalise`)."""
    out = np.zeros_like(advantages)
    for i, row in enumerate(advantages):
        own = row[mask[i]]
        if len(own) >= 2:
            out[i, mask[i]] = (own - own.mean()) / (own.std() + FLOAT32_EPS)
        elif len(own):
            out[i, mask[i]] = own - own.mean()
    return out


def minibatch_parts(keys, updates, lengths, ready, parts: int, epoch: int, length: int):
    """(index, mask), each (B, parts, ⌈length/parts⌉): a ready seed's L_i steps in the order of a permutation
    drawn from PCG64(key_i, update_i, epoch), cut into `parts` parts as even as they can be."""
    size = -(-length // parts)
    index = np.zeros((len(lengths), parts, size), np.int64)
    mask = np.zeros((len(lengths), parts, size), bool)
    for i in np.flatnonzero(ready):
        rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(keys[i]), int(updates[i]), epoch])))
        for part, chunk in enumerate(np.array_split(rng.permutation(int(lengths[i])), parts)):
            index[i, part, :len(chunk)], mask[i, part, :len(chunk)] = chunk, True
    return torch.from_numpy(index), torch.from_numpy(mask)


class Minibatch:
    """Part `index` (B, S) of every seed's rollout (`mask` 0 on padding), with the fixed targets of those steps:
    what `pgmj.agents.ppo.PPO.batch_loss` reads."""

    def __init__(self, rollout, fixed, index, mask):
        rows = torch.arange(len(index)).unsqueeze(1)
        self.observations = rollout.observations[rows, index]
        self.actions = rollout.actions[rows, index]
        self.fixed = [value[rows, index] for value in fixed]
        self.mask = mask.to(rollout.rewards.dtype)
        self.count = self.mask.sum(1).clamp(min=1.0)  # an empty part (a seed not learning now) adds 0

    def reduce(self, values, how: str):
        total = (values * self.mask).sum(1)
        return total if how == "sum" else total / self.count
