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

from pgmj.training.adapters import GYM_SEED_MODULUS, env_rows, episode_seed, make_environment
from pgmj.training.files import atomic_write_text
from pgmj.training.stats import mean_ci

EPISODES = 20
EVALUATION_STREAM = 2**32 - 1  # the first entropy word of every evaluation start seed
CSV_NAME = "evaluation.csv"
CSV_COLUMNS = ("episode", "mean", "ci", "n")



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
    env = make_environment(config, config.seed)
    if getattr(policy, "agent", None) is not None and not config.task.startswith("gym:") \
            and config.env_wrapper is None and seeds:
        with torch.no_grad(), torch.random.fork_rng(devices=[]):
            return batched_greedy_returns(policy.agent, config, env, seeds)

    def act(observation):
        return policy.act(observation, greedy=True)
    with torch.no_grad(), torch.random.fork_rng(devices=[]):
        return [episode_return(env, act, seed) for seed in seeds]


def batched_greedy_returns(agent, config, env, seeds) -> list[float]:
    """`greedy_returns` of `agent`, its episodes (one a seed) stepped as one batch of envs
    (`pgmj.training.adapters.env_rows`) and acted on by one `ActionSampler` call a step: each episode's return
    is the one it has alone (no op mixes the envs)."""
    from pgmj.agents.policies import PolicyDiverged
    from pgmj.agents.stacked import ActionSampler, own_arrays

    # in the calling thread: a pool's hand-offs beside a busy training pool's workers cost more than they save
    rows = env_rows([config], [env], len(seeds), env.step_limit, threads=1)
    try:
        sampler = ActionSampler(agent, own_arrays(agent))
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
            active = active[~lasts]
    finally:
        rows.close()
    return totals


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
    returns = greedy_returns(policy, config, seeds)
    ci = mean_ci(returns)
    return {"episodes": episodes, "mean": ci.mean, "ci": ci.half_width if ci.n > 1 else None,
            "returns": returns, "seeds": seeds}


def evaluate_run(folder, config, episodes: int = EPISODES, source=None) -> dict:
    """`evaluate` on the policy saved in run `folder` (``policy.pt``, or the file `source`, e.g. its
    ``checkpoint.pt``), loaded with the torch RNG forked: building the network draws initial
    weights, which must not move the training run's RNG."""
    from pgmj.training.policy_io import load_policy  # lazy: torch is imported by the agents only when evaluating

    with torch.random.fork_rng(devices=[]):
        return evaluate(load_policy(folder if source is None else source), config, episodes)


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


__all__ = ["EPISODES", "episode_return", "evaluate", "evaluate_run", "evaluation_seeds", "greedy_returns", "read_checkpoints",
           "record_checkpoint"]
