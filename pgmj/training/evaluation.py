"""Greedy evaluation: a trained policy's own return, without exploration, on starts it never trained on.

"Solved" in training is judged on the stochastic policy's returns. Here the policy acts
greedily (`Policy.act(observation, greedy=True)`: argmax or the Gaussian's mean) for
`EPISODES` episodes from fixed evaluation starts:

| what                 | value                                                                             |
|----------------------|-----------------------------------------------------------------------------------|
| episodes             | 20 (`EPISODES`)                                                                   |
| start seeds          | `episode_seed(EVALUATION_STREAM, j)`, j = 0, 1, ..., the same for every run, minus any that the run's own training episodes used (so they are disjoint from them) |
| statistic            | mean return and its Student-t 95% CI (`pgmj.training.stats.mean_ci`)                        |
| after training       | ``summary.json["evaluation"]``                                                    |
| at each checkpoint   | a row of ``evaluation.csv`` (episode, mean, ci, n), when the trainer is asked to   |

Evaluation runs in its own environment and under `torch.no_grad` with the torch RNG
forked, so it changes nothing in the training run it watches: the same seed still gives
the same metrics.
"""

import csv
import functools
import io
from pathlib import Path

import numpy as np
import torch

from pgmj.training.adapters import (GYM_SEED_MODULUS, env_rows, episode_seed, make_environment, steps_as_one_batch,
                                    task_shape)
from pgmj.training.files import atomic_write_text
from pgmj.training.stats import mean_ci

EPISODES = 20
EVALUATION_STREAM = 2**32 - 1  # the first entropy word of every evaluation start seed
CSV_NAME = "evaluation.csv"
CSV_COLUMNS = ("episode", "mean", "ci", "n")
NORMALISER = {"obs_mean", "obs_var"}  # the buffers `ActionSampler` reads (PPO's normalise_observations)



def training_seeds(seed: int, episodes: int) -> set:
    """The start seeds of a run's training episodes (`pgmj.training.loop`: episode_seed(seed, i)), modulo 2^31."""
    return {episode_seed(seed, episode) % GYM_SEED_MODULUS for episode in range(episodes)}


def evaluation_seeds(config, episodes: int = EPISODES) -> list[int]:
    """The first `episodes` seeds of the evaluation stream that the run's training did not use."""
    return list(_evaluation_seeds(config.seed, config.episodes, episodes))


@functools.lru_cache(maxsize=64)
def _evaluation_seeds(seed: int, budget: int, episodes: int) -> tuple:
    used, seeds, j = training_seeds(seed, budget), [], 0
    while len(seeds) < episodes:
        candidate = episode_seed(EVALUATION_STREAM, j)
        if candidate % GYM_SEED_MODULUS not in used:
            seeds.append(candidate)
        j += 1
    return tuple(seeds)


def greedy_returns(policy, config, seeds) -> list[float]:
    """The return of each greedy episode of `policy` on `config`'s task (and env_wrapper), one per seed.

    Any object with ``act(observation, greedy=True)``; a `Policy`'s is its agent's numpy
    `pgmj.agents.stacked.ActionSampler`, built once (`Policy.act`: no torch dispatch a step). A `Policy` on a pgmj
    task (no env_wrapper) plays its episodes side by side, one batch (`batched_greedy_returns`)."""
    if getattr(policy, "agent", None) is not None and steps_as_one_batch(config) and seeds:
        with torch.no_grad(), torch.random.fork_rng(devices=[]):
            return batched_greedy_returns([policy.agent], config, [seeds])[0]
    env = make_environment(config, config.seed)

    def act(observation):
        return policy.act(observation, greedy=True)
    with torch.no_grad(), torch.random.fork_rng(devices=[]):
        return [episode_return(env, act, seed) for seed in seeds]


def batched_greedy_returns(agents, config, seed_lists) -> list[list[float]]:
    """`greedy_returns` of several `agents` of one architecture on `config`'s task (`steps_as_one_batch`), agent
    k's episodes one a seed of ``seed_lists[k]``: every episode of every agent stepped as one batch of envs
    (`pgmj.training.adapters.env_rows`) and acted on by one `ActionSampler` call a step, each env's row reading
    its own agent's weights. No op mixes the envs, so each episode's return is the one it has alone
    (tests/test_evaluation.py)."""
    from pgmj.agents.policies import PolicyDiverged
    from pgmj.agents.stacked import ActionSampler, own_arrays

    counts = [len(seeds) for seeds in seed_lists]
    seeds = [seed for own in seed_lists for seed in own]
    owned = [own_arrays(agent) for agent in agents]
    read = {name for name, _ in agents[0].named_parameters()} | NORMALISER  # what the sampler reads, not PPO's rollouts
    arrays = {name: np.concatenate([np.repeat(own[name], count, axis=0) for own, count in zip(owned, counts)])
              for name in owned[0] if name in read}
    # in the calling thread: a pool's hand-offs beside a busy training pool's workers cost more than they save
    rows = env_rows([config], [None], len(seeds), task_shape(config).step_limit, threads=1)
    try:
        sampler = ActionSampler(agents[0], arrays)
        observations = np.stack([rows.reset(i, seed) for i, seed in enumerate(seeds)])
        totals, active = [0.0] * len(seeds), np.arange(len(seeds))
        while len(active):
            env_actions, _, finite = sampler.act(observations[active], None)
            if not finite.all():
                raise PolicyDiverged("its outputs are not finite")
            stepped, rewards, _, lasts = rows.step(active, env_actions)
            for i, reward in zip(active.tolist(), rewards.tolist()):
                totals[i] += reward
            observations[active] = stepped
            if lasts.any():  # the envs still playing, and the sampler over their rows' weights
                active = active[~lasts]
                sampler = ActionSampler(agents[0], {name: array[active] for name, array in arrays.items()})
    finally:
        rows.close()
    ends = np.cumsum(counts).tolist()
    return [totals[end - count:end] for count, end in zip(counts, ends)]


def episode_return(env, act, seed) -> float:
    """The return of one episode of `env` (a `pgmj.training.adapters` environment), from `env.reset(seed)`,
    acting by `act(observation)`."""
    observation, total, last = env.reset(seed), 0.0, False
    while not last:
        observation, reward, _, last = env.step(act(observation))
        total += reward
    return total


def evaluate(policy, config, episodes: int = EPISODES) -> dict:
    """Greedy evaluation of `policy` on the run `config`: a JSON-ready dict for summary.json."""
    seeds = evaluation_seeds(config, episodes)
    return _result(greedy_returns(policy, config, seeds), seeds, episodes)


def _result(returns, seeds, episodes) -> dict:
    ci = mean_ci(returns)
    return {"episodes": episodes, "mean": ci.mean, "ci": ci.half_width if ci.n > 1 else None,
            "returns": returns, "seeds": seeds}


def evaluate_run(folder, config, episodes: int = EPISODES, source=None) -> dict:
    """`evaluate` on the policy saved in run `folder` (``policy.pt``, or the file `source`, e.g. its
    ``checkpoint.pt``), loaded with the torch RNG forked: building the network draws initial
    weights, which must not move the training run's RNG."""
    return evaluate_runs([(folder, config)], episodes, [source])[0]


def evaluate_runs(runs, episodes: int = EPISODES, sources=None) -> list[dict]:
    """`evaluate_run` of runs [(folder, config)] of one agent and task (`pgmj.training.loop.group_key`), their
    episodes played as one batch where the task allows (`batched_greedy_returns`): the training loop evaluates the
    seeds that finish in the same round together. Each run's result is the one it has alone."""
    from pgmj.training.policy_io import load_policy  # lazy: torch is imported by the agents only when evaluating

    sources = sources or [None] * len(runs)
    with torch.random.fork_rng(devices=[]):
        policies = [load_policy(folder if source is None else source) for (folder, _), source in zip(runs, sources)]
    seed_lists = [evaluation_seeds(config, episodes) for _, config in runs]
    first = runs[0][1]
    if len(runs) > 1 and steps_as_one_batch(first) and all(seed_lists):
        with torch.no_grad(), torch.random.fork_rng(devices=[]):
            returns = batched_greedy_returns([policy.agent for policy in policies], first, seed_lists)
    else:
        returns = [greedy_returns(policy, config, seeds)
                   for policy, (_, config), seeds in zip(policies, runs, seed_lists)]
    return [_result(own, seeds, episodes) for own, seeds in zip(returns, seed_lists)]


def record_checkpoint(folder, config, episode: int, episodes: int = EPISODES, source=None) -> dict:
    """`evaluate_run` at training episode `episode`, written as a row of ``folder/evaluation.csv``.

    Rows from `episode` on are replaced (a resumed run redoes them); the file is rewritten atomically."""
    result = evaluate_run(folder, config, episodes, source)
    rows = [row for row in read_checkpoints(folder) if row["episode"] < episode]
    rows.append({"episode": episode, "mean": result["mean"], "ci": result["ci"], "n": episodes})
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, CSV_COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows({k: ("" if v is None else repr(v) if isinstance(v, float) else v) for k, v in row.items()}
                     for row in rows)
    atomic_write_text(Path(folder) / CSV_NAME, buffer.getvalue())
    return result


def read_checkpoints(folder) -> list[dict]:
    """``evaluation.csv`` as dicts (episode, mean, ci, n); empty if the run has none."""
    path = Path(folder) / CSV_NAME
    if not path.is_file():
        return []
    with open(path, newline="") as file:
        return [{"episode": int(row["episode"]), "mean": float(row["mean"]),
                 "ci": float(row["ci"]) if row["ci"] else np.nan, "n": int(row["n"])}
                for row in csv.DictReader(file)]


__all__ = ["EPISODES", "episode_return", "evaluate", "evaluate_run", "evaluate_runs", "evaluation_seeds",
           "greedy_returns", "read_checkpoints", "record_checkpoint"]
