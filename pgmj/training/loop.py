"""``pgmj train``: train one agent on one task, with metrics, checkpoints and exact resume.

    pgmj train --task cartpole/balance_v0 --agent ppo --seed 0 --episodes 1000 --out runs/ppo0
    pgmj train --agent actor-critic:paper --help     # that agent's own flags
    pgmj train --resume runs/ppo0

A run is a folder: ``config.json`` (the run's settings, the agent's
hyper-parameters that it uses and only those, and the package versions),
``metrics.csv`` (one row an episode), ``checkpoint.pt`` (model, optimiser,
torch RNG, metrics; every `checkpoint_every` episodes, written atomically),
``policy.pt`` (the weights, for `load_policy`) and ``summary.json``.

Bad input is one sentence (ValueError) before anything is written: a flag the
agent does not use, a meaningless combination, a checkpoint with missing or
misfitting entries. A policy whose outputs or weights stop being finite ends the
run with "the policy diverged at episode N" (`PolicyDiverged`, a ValueError),
leaving the last checkpoint written, which was finite, in place.

Determinism: torch is seeded once from `seed`; episode i's start state is drawn
from a seed derived from (seed, i), so a resumed run replays the same starts.
On CPU the same config gives bit-identical metrics (wall_time aside).

A task is ``domain/task`` (`pgmj.tasks.load`) or ``gym:ID`` (`gymnasium.make`,
e.g. ``gym:CartPole-v1`` for Gym's analytic original, ``gym:pgmj/CartPole-v1``).
"""

import dataclasses
import json
import time
from pathlib import Path

import numpy as np
import torch

from pgmj.agents.policies import Batch, PolicyDiverged, spec_to_dict
from pgmj.training import evaluation, tensorboard_scalars
from pgmj.training.adapters import episode_seed
from pgmj.training.config import (RUNNING_REWARD_ALPHA, TrainConfig, criterion_met, fingerprint, parse_criterion,
                                  run_name)
from pgmj.training.files import RunLock, atomic_torch_save, atomic_write_text, versions
from pgmj.training.policy_io import load_agent_state, non_finite_parameter
from pgmj.training.progress import progress_bar
from pgmj.training.run_files import (METRIC_COLUMNS, build_run, finished_summary, judge_folder, open_run,
                                     record_episodes, run_done, run_summary, write_metrics)

__all__ = ["train", "check_weights_finite"]

# ---------------------------------------------------------------------------------------------------------------------
# The training loop
# ---------------------------------------------------------------------------------------------------------------------

def check_weights_finite(agent):
    broken = non_finite_parameter(agent)
    if broken is not None:
        raise PolicyDiverged(f"its weights {broken} are not finite after an update")


def _restore(checkpoint: dict, agent, path, what: str = "agent"):
    """The agent, its optimiser and torch's RNG as the checkpoint saved them; one sentence if they do not fit.
    `open_run` calls it on a copy of the agent first (its `check`), before anything is written."""
    load_agent_state(agent, checkpoint["agent"], path, what)
    try:
        if agent.optimizer is not None:
            agent.optimizer.load_state_dict(checkpoint["optimizer"])
        torch.Generator().set_state(checkpoint["torch_rng"])  # tried on a generator of its own first
        torch.set_rng_state(checkpoint["torch_rng"])
    except (RuntimeError, TypeError, ValueError, KeyError, AttributeError, IndexError) as error:
        raise ValueError(f"{path}: the saved optimiser or random state does not fit this {what} "
                         f"({type(error).__name__})") from None


def train(config: TrainConfig, out, progress: bool = True, position: int | None = None,
          evaluate_checkpoints: bool = False, tensorboard=None, extend: bool = False) -> dict:
    """Trains (or resumes) the run `config` in folder `out`; returns its summary.

    `position` puts the progress bar on that terminal line (one per parallel
    worker) and clears it when the run ends; when stderr is not a terminal,
    progress is one line every >= 10 s instead (`pgmj.training.progress`). The summary
    holds the final policy's greedy evaluation (`pgmj.training.evaluation`);
    `evaluate_checkpoints` evaluates it at every checkpoint too, into
    ``evaluation.csv``. `tensorboard`, a folder, gets the metrics of every
    episode as TensorBoard scalars (`pgmj.training.tensorboard_scalars`). While it
    writes, the run holds ``out/.lock``: a second process on the same folder
    is refused with one sentence (FileExistsError). The folder is judged
    (`pgmj.training.run_files.open_run`) holding the lock, so two runs started
    on one fresh folder cannot both pass. `extend`: the folder's run may have
    other episodes than `config` (``pgmj train --resume DIR --episodes N``)."""
    out = Path(out)
    if config.engine == "lockstep":  # pgmj.training.lockstep: the same run files, seeds batched
        from pgmj.training.lockstep import train_lanes

        (result,) = train_lanes([(config, out)], progress=progress, position=position,
                                evaluate_checkpoints=evaluate_checkpoints, tensorboard=tensorboard, extend=extend)
        if isinstance(result, Exception):
            raise result
        return result
    torch.set_num_threads(1)
    what = f"{config.agent}:{config.preset} agent"

    # A new run: everything that can fail on bad input fails before the folder is made. Judged once without
    # the lock, so that a foreign folder gets no lock file; judged again holding it, which is the verdict.
    built = build_run(config, tensorboard) if judge_folder(config, out, extend) is None else None
    with RunLock(out):
        checkpoint, stored = open_run(config, out, extend=extend, check=_restore)
        if checkpoint is not None and run_done(config, checkpoint["metrics"], checkpoint["solved_at"]):
            record_episodes(out, config, stored)
            return finished_summary(config, out, checkpoint, evaluate_checkpoints)
        env, agent = build_run(config, tensorboard, checkpoint is not None) \
            if built is None or checkpoint is not None else built
        criterion = parse_criterion(config.criterion)
        columns = METRIC_COLUMNS + agent.LOSS_NAMES
        rows, running_reward, solved_at, start, wall_before = [], 0.0, None, 0, 0.0
        if checkpoint is not None:
            _restore(checkpoint, agent, out / "checkpoint.pt", what)
            rows = [list(row) for row in checkpoint["metrics"]]
            running_reward = checkpoint["running_reward"]
            solved_at = checkpoint["solved_at"]
            start, wall_before = len(rows), checkpoint["wall_time"]
        if stored is not None:
            record_episodes(out, config, stored)
        else:
            atomic_write_text(out / "config.json", json.dumps(
                {"config": dataclasses.asdict(config), "versions": versions()}, indent=2) + "\n")

        def save(finished: bool, wall_time: float):
            state = {"agent": agent.state_dict(), "config": dataclasses.asdict(config),
                     "observation_size": env.observation_size, "action_spec": spec_to_dict(env.action_spec)}
            atomic_torch_save({"format": "pgmj-policy", **state}, out / "policy.pt")
            write_metrics(out / "metrics.csv", columns, rows)
            optimizer = agent.optimizer.state_dict() if agent.optimizer is not None else {}
            atomic_torch_save({"format": "pgmj-checkpoint", **state, "fingerprint": fingerprint(state["config"]),
                               "optimizer": optimizer,
                               "torch_rng": torch.get_rng_state(), "metrics": rows, "running_reward": running_reward,
                               "solved_at": solved_at, "wall_time": wall_time, "finished": finished},
                              out / "checkpoint.pt")
            if evaluate_checkpoints:
                evaluation.record_checkpoint(out, config, len(rows))

        returns = [row[1] for row in rows]
        checkpointed = list(rows)  # the rows of the last checkpoint written
        clock = time.perf_counter()
        bar = progress_bar(total=config.episodes, initial=start, disable=not progress, unit="ep", position=position,
                           desc=f"{config.agent}:{config.preset} {config.task} s{config.seed}")
        scalars = tensorboard_scalars.EpisodeScalars(tensorboard, run_name(config))
        finished = solved_at is not None and config.until_solved
        episode = start
        while not finished and episode < config.episodes:
            # Roll out one episode; update every `agent.update_every` steps and at its end.
            observation = env.reset(episode_seed(config.seed, episode))
            segment_obs, segment_actions, segment_rewards = [], [], []
            episode_return, length, losses = 0.0, 0, {name: [] for name in agent.LOSS_NAMES}
            try:
                while True:
                    env_action, action = agent.act(observation)
                    next_observation, reward, discount, last = env.step(env_action)
                    segment_obs.append(observation)
                    segment_actions.append(action)
                    segment_rewards.append(reward)
                    episode_return += reward
                    length += 1
                    if last or (agent.update_every and len(segment_rewards) >= agent.update_every):
                        batch = Batch(segment_obs, segment_actions, segment_rewards, next_observation,
                                      discount, last)
                        for name, value in agent.update(batch).items():
                            losses[name].append(value)
                        check_weights_finite(agent)
                        segment_obs, segment_actions, segment_rewards = [], [], []
                    if last:
                        break
                    observation = next_observation
            except PolicyDiverged as error:
                bar.close()
                scalars.close()
                kept = f"the last good checkpoint, episode {len(checkpointed)}, is kept" if checkpointed \
                    else "no checkpoint was written"
                raise PolicyDiverged(f"the policy diverged at episode {episode + 1} ({error}); {kept} in {out}") from None

            episode += 1
            returns.append(episode_return)
            running_reward = RUNNING_REWARD_ALPHA * episode_return + (1 - RUNNING_REWARD_ALPHA) * running_reward
            mean100 = float(np.mean(returns[-100:]))
            wall_time = wall_before + time.perf_counter() - clock
            rows.append([episode, episode_return, length, running_reward, mean100, wall_time]
                        + [float(np.mean(losses[name])) if losses[name] else 0.0 for name in agent.LOSS_NAMES])
            if solved_at is None and criterion_met(criterion, running_reward, mean100, episode):
                solved_at = episode
                finished = config.until_solved
            finished = finished or episode >= config.episodes
            bar.update(1)
            bar.set_postfix(running_reward=f"{running_reward:.1f}", mean100=f"{mean100:.1f}")
            scalars.write(dict(zip(columns, rows[-1])))
            if finished or episode % config.checkpoint_every == 0:
                save(finished, wall_time)
                checkpointed[:] = rows
        bar.close()
        scalars.close()
        wall_time = wall_before + time.perf_counter() - clock
        summary = run_summary(config, rows, solved_at, rows[-1][5] if rows else wall_time)
        summary["evaluation"] = evaluation.evaluate_run(out, config)
        atomic_write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
        return summary
