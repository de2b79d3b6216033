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

With N envs a seed (CleanRL's num_envs), a round hands the agent N segments a seed (rows b·N + n); the seed's
row of a `Rollout` is one rollout of all of them, each round's N segments appended in env order, so GAE and
its bootstraps follow each env's own trajectory (every segment ends with its own next observation), and the
rollout is complete at N·``rollout_steps`` steps (num_envs × num_steps). The buffers that follow N (G, the
pending steps) are shaped for it by `shape_for_envs`, and a saved state_dict says its own (`saved_envs`).

The running statistics are Gymnasium's RunningMeanStd (`running_update`, Chan et al.'s parallel update) of
the observations, and of the discounted return G_t = γ G_{t−1} + r_t for NormalizeReward's scale
(`scale_rewards`), updated in the order the steps were taken: at N > 1 one G an env, and at each tick the
seed's one variance takes in its live envs' G as one batch, as NormalizeReward over a vector env does.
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
    """Each seed's steps laid flat (see the module); `ready` (B,) bool: the seeds that learn from theirs now;
    `envs`: N, the envs whose segments each round appends, in env order."""

    def __init__(self, observations, actions, rewards, mask, ends, next_observations, last_discounts, episode_over,
                 ready, envs: int = 1):
        self.observations, self.actions = torch.as_tensor(observations), torch.as_tensor(actions)
        self.rewards = torch.as_tensor(rewards)
        self.mask = torch.as_tensor(mask).to(self.rewards.dtype)
        self.ends, self.next_observations = np.asarray(ends), torch.as_tensor(next_observations)
        self.last_discounts, self.episode_over = np.asarray(last_discounts), np.asarray(episode_over)
        self.ready, self.envs = np.asarray(ready), int(envs)
        self.lengths = self.mask.sum(1).numpy().astype(np.int64)
        self.count = self.mask.sum(1).clamp(min=1.0)

    def __len__(self):
        return len(self.ready)

    def reduce(self, values, how: str):
        total = (values * self.mask).sum(1)
        return total if how == "sum" else total / self.count

    def step_grid(self) -> np.ndarray:
        """(B, K, N) int: the flat position of each seed's step at tick τ on env n (−1: none). A round's N
        segments were stepped side by side, so a tick is the round's offset (the seed's longest segment of each
        round before it) plus the step's place in its segment; at N = 1 a step's tick is its position."""
        B, N = len(self), self.envs
        ticks, envs, total = [], [], np.zeros(B, np.int64)
        for i in range(B):
            last = np.flatnonzero(self.ends[i, :self.lengths[i]])
            lengths = np.diff(np.concatenate([[-1], last]))
            first = last - lengths + 1  # the segments lie packed, one after another from position 0
            round_ticks = lengths.reshape(-1, N).max(1)  # whole rounds only: a round appends its N segments at once
            offsets = np.concatenate([[0], np.cumsum(round_ticks)])[:len(round_ticks)].repeat(N)
            within = np.arange(self.lengths[i]) - np.repeat(first, lengths)
            ticks.append(np.repeat(offsets, lengths) + within)
            envs.append(np.repeat(np.arange(len(lengths)) % N, lengths))
            total[i] = round_ticks.sum()
        grid = np.full((B, int(total.max(initial=0)), N), -1, np.int64)
        for i in range(B):
            grid[i, ticks[i], envs[i]] = np.arange(self.lengths[i])
        return grid


class Pending:
    """The steps a seed holds until its rollout is complete: fixed-size buffers registered on `agent`
    (`capacity` steps: rollout_steps·N, over the seed's N envs), so that they are stacked over seeds and saved
    with the weights. The k-th is the `COLUMNS`[k] of the `Rollout` it will go into."""

    COLUMNS = ("observations", "actions", "rewards", "ends", "next_observations", "last_discounts", "episode_over")
    NAMES = tuple(f"pending_{column}" for column in COLUMNS) + ("pending_count",)

    @staticmethod
    def register(agent, capacity: int, observation_size: int, action_shape: tuple, discrete: bool):
        for name, (shape, dtype) in Pending.shapes(capacity, observation_size, action_shape, discrete).items():
            agent.register_buffer(name, torch.zeros(shape, dtype=dtype))

    @staticmethod
    def shapes(capacity: int, observation_size: int, action_shape: tuple, discrete: bool) -> dict:
        """{buffer name: (shape, dtype)}."""
        return {"pending_observations": ((capacity, observation_size), torch.float32),
                "pending_actions": ((capacity,) + action_shape, torch.int64 if discrete else torch.float32),
                "pending_rewards": ((capacity,), torch.float32), "pending_ends": ((capacity,), torch.bool),
                "pending_next_observations": ((capacity, observation_size), torch.float32),
                "pending_last_discounts": ((capacity,), torch.float64),
                "pending_episode_over": ((capacity,), torch.bool), "pending_count": ((), torch.int64)}


def env_buffer_shapes(agent, envs: int) -> dict:
    """{name: (shape, dtype)} of `agent`'s buffers whose shape follows N, the envs a seed: the running return G,
    one an env (a scalar at N = 1), and the pending steps, N·``rollout_steps`` of them."""
    config, shapes = agent.config, {}
    if config.normalise_rewards:
        shapes["return_running"] = ((() if envs == 1 else (envs,)), torch.float64)
    if config.rollout_steps:
        pending = Pending.shapes(envs * config.rollout_steps, agent.pending_observations.shape[1],
                                 tuple(agent.pending_actions.shape[1:]), agent.head.discrete)
        shapes |= {name: shape for name, shape in pending.items() if name != "pending_count"}
    return shapes


def envs_of(agent) -> int | None:
    """The N that `agent`'s buffers are shaped for (None: none of them follows N)."""
    if agent.config.normalise_rewards:
        return 1 if agent.return_running.dim() == 0 else agent.return_running.shape[0]
    if agent.config.rollout_steps:
        return agent.pending_observations.shape[0] // agent.config.rollout_steps
    return None


def shape_for_envs(agent, envs: int):
    """`agent`'s buffers that follow N shaped for `envs` (before it is stacked): one whose shape changes starts
    at zero (no pending steps, G = 0)."""
    for name, (shape, dtype) in env_buffer_shapes(agent, envs).items():
        if tuple(getattr(agent, name).shape) != shape:
            setattr(agent, name, torch.zeros(shape, dtype=dtype))


def saved_envs(config, state_dict: dict, prefix: str = "") -> int | None:
    """The N a state_dict's buffers were shaped for, read off its G or its pending steps (None: it cannot say)."""
    running, pending = state_dict.get(prefix + "return_running"), state_dict.get(prefix + "pending_observations")
    if config.normalise_rewards and isinstance(running, torch.Tensor) and running.dim() <= 1:
        return 1 if running.dim() == 0 else running.shape[0]
    if config.rollout_steps and isinstance(pending, torch.Tensor) and pending.dim() == 2 \
            and pending.shape[0] % config.rollout_steps == 0:
        return pending.shape[0] // config.rollout_steps
    return None


@torch.no_grad()
def restart_episodes(agent):
    """Each of `agent`'s envs starts a new episode (a loaded agent's do: a resumed run starts its N envs afresh):
    its G is 0 from its next step on, after its pending steps if it has some (their last segment is marked as
    its episode's end). At N = 1 a checkpoint is taken at an episode's end, where this changes nothing."""
    if not agent.config.normalise_rewards:
        return
    running = agent.return_running.view(-1)  # (N,): one G an env
    envs = len(running)
    held = int(agent.pending_count) if agent.config.rollout_steps else 0
    ends = np.flatnonzero(agent.pending_ends[:held].numpy()) if held else np.zeros(0, np.int64)
    for env in range(envs):
        own = ends[env::envs]  # the pending segments lie in rounds of N, in env order
        if len(own):
            agent.pending_episode_over[int(own[-1])] = True
        else:
            running[env] = 0.0


def gather(buffers: dict, segments, rollout_steps: int, length: int, envs: int = 1) -> Rollout:
    """This round's `Rollout`, one row a seed: its pending steps (if it keeps any), then its new segments, those
    of rows b·N ... b·N + N − 1 of `segments` (its N envs) in env order. A seed whose steps reach `rollout_steps`
    (over its N envs; 0: every seed, every round) is ready, and its pending steps are cleared; the others keep
    this round's segments. Rows are padded to `length` steps."""
    B = len(segments) // envs
    size = segments.observations.shape[-1]
    out = {"observations": np.zeros((B, length, size), np.float32),
           "actions": np.zeros((B, length) + tuple(segments.actions.shape[2:]), segments.actions.numpy().dtype),
           "rewards": np.zeros((B, length), np.float32), "ends": np.zeros((B, length), bool),
           "next_observations": np.zeros((B, length, size), np.float32), "last_discounts": np.zeros((B, length)),
           "episode_over": np.zeros((B, length), bool)}
    mask, ready = np.zeros((B, length), bool), np.ones(B, bool)
    seg_obs, seg_actions = segments.observations.numpy(), segments.actions.numpy()
    seg_rewards, seg_next = segments.rewards.numpy(), segments.next_observations.numpy()
    lengths = segments.lengths.astype(np.int64)
    pending = {column: buffers[f"pending_{column}"].numpy() for column in Pending.COLUMNS} if rollout_steps else None
    count = buffers["pending_count"].numpy() if rollout_steps else None

    def put(columns, i, offset, row) -> int:
        """Segment `row` into seed i's row of `columns` at `offset`, its end marked; the offset after it."""
        n = int(lengths[row])
        columns["observations"][i, offset:offset + n] = seg_obs[row, :n]
        columns["actions"][i, offset:offset + n] = seg_actions[row, :n]
        columns["rewards"][i, offset:offset + n] = seg_rewards[row, :n]
        end = offset + n - 1
        columns["ends"][i, end], columns["next_observations"][i, end] = True, seg_next[row]
        columns["last_discounts"][i, end] = segments.last_discounts[row]
        columns["episode_over"][i, end] = segments.episode_over[row]
        return offset + n

    for i in range(B):
        own = range(i * envs, (i + 1) * envs)
        held = int(count[i]) if rollout_steps else 0
        if rollout_steps and held + int(lengths[own.start:own.stop].sum()) < rollout_steps:  # kept for the next round
            ready[i] = False
            for row in own:
                held = put(pending, i, held, row)
            count[i] = held
            continue
        if held:
            for column in Pending.COLUMNS:
                out[column][i, :held] = pending[column][i, :held]
            for column in Pending.COLUMNS[3:]:
                pending[column][i] = 0
            count[i] = 0
        for row in own:
            held = put(out, i, held, row)
        mask[i, :held] = True
    return Rollout(out["observations"], out["actions"], out["rewards"], mask, out["ends"], out["next_observations"],
                   out["last_discounts"], out["episode_over"], ready, envs)


def scale_rewards(buffers: dict, rollout: Rollout, gamma: float) -> np.ndarray:
    """r_t / √(Var[G] + ε), clipped at ±`REWARD_CLIP`, as NormalizeReward over N envs: at each tick
    (`Rollout.step_grid`) each live env's G ← γG + r (one G an env, back to 0 after its episode's end), the
    seed's one variance takes in those G (a batch: count the live envs), then their rewards are scaled; the
    ready seeds' buffers advanced. At N = 1: one G, taken in a step at a time."""
    rewards = rollout.rewards.numpy().astype(np.float64)
    B, N = len(rollout), rollout.envs
    running = buffers["return_running"].numpy().reshape(B, N)  # a view: G of each env's episode under way
    mean, var = buffers["return_mean"].numpy(), buffers["return_var"].numpy()
    count = buffers["return_count"].numpy()
    scaled = np.zeros_like(rewards)
    grid = rollout.step_grid()
    rows = np.arange(B)[:, None]
    for tick in range(grid.shape[1]):
        at = grid[:, tick]
        live = (at >= 0) & rollout.ready[:, None]
        seeds = live.any(1)
        if not seeds.any():
            break
        position = np.where(live, at, 0)
        reward = rewards[rows, position]
        running[live] = running[live] * gamma + reward[live]
        taken = live[seeds].sum(1).astype(np.float64)
        batch_mean = (running[seeds] * live[seeds]).sum(1) / taken
        batch_var = (((running[seeds] - batch_mean[:, None]) * live[seeds]) ** 2).sum(1) / taken
        mean[seeds], var[seeds], count[seeds] = running_update(mean[seeds], var[seeds], count[seeds], batch_mean,
                                                               batch_var, taken)
        seed, env = np.nonzero(live)
        scaled[seed, at[seed, env]] = np.clip(reward[seed, env] / np.sqrt(var[seed] + STATISTICS_EPS),
                                              -REWARD_CLIP, REWARD_CLIP)
        running[live & rollout.episode_over[rows, position]] = 0.0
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
