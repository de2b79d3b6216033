"""The lockstep training loop: N seeds of one agent and task in one process, one round at a time.

A round: every lane (seed) steps its own environment, one batched policy
forward for all lanes per step, until its next update point (its agent's
`update_every` steps, or its episode's end); then every lane's segment goes
into one batched update (`pgmj.training.lockstep.learners`). So each lane sees exactly
the sequence of (segment, update) that it would alone: a seed's metrics do
not depend on which seeds share its batch.

Randomness: lane i's actions are drawn from its own generator, PCG64 seeded
with (seed, `SAMPLER_STREAM`), T numbers a round (T fixed per agent and task);
torch is seeded with the seed before the agent is built, as in `pgmj.training.loop`,
so both engines start from the same weights. The generator's state is in the
checkpoint, so `--resume` continues exactly.

Run folders, metrics, checkpoints and summaries are those of `pgmj.training.loop`,
with one saving: every `checkpoint_every` episodes only checkpoint.pt is
written (it holds the weights, the optimiser, the sampler and the metrics, so
`--resume` and `load_policy` need nothing else); policy.pt and metrics.csv are
written when the run ends. `wall_time` is the group's wall clock (the lanes
run together).
"""

import dataclasses
import json
import math
import time
from pathlib import Path

import numpy as np
import torch

from pgmj.agents.policies import CategoricalHead, PolicyDiverged, spec_to_dict
from pgmj.training.adapters import episode_seed
from pgmj.training import evaluation, tensorboard_scalars
from pgmj.training.config import RUNNING_REWARD_ALPHA, criterion_met, fingerprint, parse_criterion, run_name
from pgmj.training.files import RunLock, atomic_torch_save, atomic_write_text, versions
from pgmj.training.lockstep.learners import Segments, make_learner
from pgmj.training.lockstep.nets import Actor, Stack
from pgmj.training.policy_io import load_agent_state
from pgmj.training.progress import progress_bar
from pgmj.training.run_files import (METRIC_COLUMNS, build_run, finished_summary, judge_folder, open_run,
                                     record_episodes, run_done, run_summary, write_metrics)

SAMPLER_STREAM = 0x10C5  # lane i's sampler: PCG64(SeedSequence([seed, SAMPLER_STREAM]))


def group_key(config) -> tuple:
    """Lanes of one group share the architecture, the update and the task."""
    return (config.task, config.agent, config.preset, json.dumps(config.hyper_parameters, sort_keys=True),
            config.env_wrapper)


def checked_lane_optimizer(saved: dict, agent, path) -> dict | None:
    """A checkpoint's lockstep optimiser state ({"step", name: {exp_avg, exp_avg_sq}}, as
    `BatchedOptimizer.lane_state` writes it), checked against `agent`'s parameters; one sentence otherwise."""
    state = saved.get("lockstep")
    if not state:
        return None
    problem = None
    if not isinstance(state, dict) or not isinstance(state.get("step"), (int, float)) \
            or not 0 <= state["step"] < math.inf:
        problem = "has no step count"
    else:
        parameters = dict(agent.named_parameters())
        for name, moments in state.items():
            if name == "step":
                continue
            if name not in parameters or not isinstance(moments, dict) or any(
                    not isinstance(moments.get(key), torch.Tensor) or moments[key].shape != parameters[name].shape
                    for key in ("exp_avg", "exp_avg_sq")):
                problem = f"does not fit parameter {name}"
                break
        groups = agent.optimizer.param_groups if agent.optimizer is not None else ()
        optimised = {id(p) for group in groups for p in group["params"]}
        missing = [n for n, p in parameters.items() if id(p) in optimised and n not in state]
        if problem is None and missing and not isinstance(agent.optimizer, torch.optim.SGD):
            problem = f"lacks parameter {missing[0]}"
    if problem is not None:
        raise ValueError(f"{path}: its optimiser state {problem}; it is not this run's checkpoint")
    return state


def sampler_state(checkpoint: dict, path) -> dict:
    """The checkpoint's lane sampler, a PCG64 state; one sentence otherwise."""
    try:
        state = json.loads(checkpoint["sampler_rng"])
        np.random.PCG64().state = state  # tried on a generator of its own
    except (TypeError, ValueError, KeyError) as error:
        raise ValueError(f"{path}: its sampler_rng is not a PCG64 state ({type(error).__name__})") from None
    return state


def check_lane_checkpoint(checkpoint: dict, agent, path):
    """`open_run`'s check of what only lockstep saves, before anything is written: the sampler, the optimiser."""
    sampler_state(checkpoint, path)
    checked_lane_optimizer(checkpoint["optimizer"], agent, path)


class Lane:
    """One seed's run: its folder, agent, environment, sampler and metrics (as `pgmj.training.loop.train` keeps them)."""

    def __init__(self, config, out, evaluate_checkpoints: bool = False, tensorboard=None, extend: bool = False):
        self.config, self.out = config, Path(out)
        self.evaluate_checkpoints = evaluate_checkpoints
        self.summary, self.lock, self.scalars = None, None, None
        # As `pgmj.training.loop.train`: a new run's bad input fails before its folder is made; the folder is
        # judged without the lock (a foreign one gets no lock file), then again holding it: that is the verdict.
        built = build_run(config, tensorboard) if judge_folder(config, self.out, extend) is None else None
        self.lock = RunLock(self.out)  # held until the run finishes or fails (`release`)
        self.lock.__enter__()
        try:
            checkpoint, stored = open_run(config, self.out, ("sampler_rng",), extend, check=check_lane_checkpoint)
            if checkpoint is not None and run_done(config, checkpoint["metrics"], checkpoint["solved_at"]):
                record_episodes(self.out, config, stored)
                self.summary = finished_summary(config, self.out, checkpoint, evaluate_checkpoints)
                self.release()
                return
            if built is None or checkpoint is not None:
                built = build_run(config, tensorboard, checkpoint is not None)
            self.env, self.agent = built
            self.start(config, checkpoint, tensorboard)
            if stored is not None:
                record_episodes(self.out, config, stored)
        except BaseException:
            self.release()
            raise

    def start(self, config, checkpoint, tensorboard):
        """The lane's state: fresh (config.json written), or the checkpoint's (checked by `open_run`)."""
        path = self.out / "checkpoint.pt"
        self.criterion = parse_criterion(config.criterion)
        self.columns = METRIC_COLUMNS + self.agent.LOSS_NAMES
        self.rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([config.seed, SAMPLER_STREAM])))
        self.rows, self.running_reward, self.solved_at, self.wall_before = [], 0.0, None, 0.0
        self.saved_optimizer = None
        if checkpoint is not None:
            load_agent_state(self.agent, checkpoint["agent"], path, f"{config.agent}:{config.preset} agent")
            self.rows = [list(row) for row in checkpoint["metrics"]]
            self.running_reward, self.solved_at = checkpoint["running_reward"], checkpoint["solved_at"]
            self.wall_before = checkpoint["wall_time"]
            self.rng.bit_generator.state = sampler_state(checkpoint, path)
            self.saved_optimizer = checked_lane_optimizer(checkpoint["optimizer"], self.agent, path)
        else:
            atomic_write_text(self.out / "config.json", json.dumps(
                {"config": dataclasses.asdict(config), "versions": versions()}, indent=2) + "\n")
        self.scalars = tensorboard_scalars.EpisodeScalars(tensorboard, run_name(config))
        self.returns = [row[1] for row in self.rows]
        self.episode = len(self.rows)
        self.checkpointed = len(self.rows)
        self.finished = (self.solved_at is not None and config.until_solved) or self.episode >= config.episodes

    def begin_episode(self) -> np.ndarray:
        self.episode_return, self.length = 0.0, 0
        self.losses = {name: [] for name in self.agent.LOSS_NAMES}
        return self.env.reset(episode_seed(self.config.seed, self.episode))

    def end_episode(self, wall: float, optimizer_state):
        config = self.config
        self.episode += 1
        self.returns.append(self.episode_return)
        alpha = RUNNING_REWARD_ALPHA
        self.running_reward = alpha * self.episode_return + (1 - alpha) * self.running_reward
        mean100 = float(np.mean(self.returns[-100:]))
        wall_time = self.wall_before + wall
        self.rows.append([self.episode, self.episode_return, self.length, self.running_reward, mean100, wall_time]
                         + [float(np.mean(self.losses[n])) if self.losses[n] else 0.0 for n in self.agent.LOSS_NAMES])
        self.scalars.write(dict(zip(self.columns, self.rows[-1])))
        if self.solved_at is None and criterion_met(self.criterion, self.running_reward, mean100,
                                                               self.episode):
            self.solved_at = self.episode
            self.finished = config.until_solved
        self.finished = self.finished or self.episode >= config.episodes
        if self.finished or self.episode % config.checkpoint_every == 0:
            self.save(wall_time, optimizer_state())

    def save(self, wall_time: float, optimizer_state):
        """checkpoint.pt (everything `--resume` and `load_policy` need); policy.pt and metrics.csv too at the end."""
        config, agent = self.config, self.agent
        state = {"agent": {k: v.clone() for k, v in agent.state_dict().items()}, "config": dataclasses.asdict(config),
                 "observation_size": self.env.observation_size, "action_spec": spec_to_dict(self.env.action_spec)}
        if self.finished:
            atomic_torch_save({"format": "pgmj-policy", **state}, self.out / "policy.pt")
            write_metrics(self.out / "metrics.csv", self.columns, self.rows)
        atomic_torch_save({"format": "pgmj-checkpoint", **state, "fingerprint": fingerprint(state["config"]),
                           "optimizer": {"lockstep": optimizer_state},
                           "torch_rng": torch.get_rng_state(), "metrics": self.rows,
                           "running_reward": self.running_reward, "solved_at": self.solved_at,
                           "wall_time": wall_time, "finished": self.finished,
                           "sampler_rng": json.dumps(self.rng.bit_generator.state)}, self.out / "checkpoint.pt")
        self.checkpointed = len(self.rows)
        if self.evaluate_checkpoints:
            result = evaluation.record_checkpoint(self.out, config, len(self.rows), source=self.out / "checkpoint.pt")
            if self.finished:  # the final policy's: `finish` reuses it rather than play the same episodes again
                self.final_evaluation = result

    def finish(self) -> dict:
        rows = self.rows
        self.summary = run_summary(self.config, rows, self.solved_at,
                                           rows[-1][5] if rows else self.wall_before)
        final = getattr(self, "final_evaluation", None)
        self.summary["evaluation"] = final if final is not None else evaluation.evaluate_run(self.out, self.config)
        atomic_write_text(self.out / "summary.json", json.dumps(self.summary, indent=2) + "\n")
        self.release()
        return self.summary

    def release(self):
        """Closes the TensorBoard file and lets go of the run folder's lock (idempotent)."""
        if self.scalars is not None:
            self.scalars.close()
        if self.lock is not None:
            self.lock.__exit__(None, None, None)
            self.lock = None

    def diverged(self, error) -> PolicyDiverged:
        self.release()
        kept = f"the last good checkpoint, episode {self.checkpointed}, is kept" if self.checkpointed \
            else "no checkpoint was written"
        return PolicyDiverged(f"the policy diverged at episode {self.episode + 1} ({error}); {kept} in {self.out}")


def train_lanes(jobs, progress: bool = True, position: int | None = None, evaluate_checkpoints: bool = False,
                tensorboard=None, extend: bool = False) -> list:
    """Trains (or resumes) the runs [(TrainConfig, folder)] of one `group_key` in lockstep.

    Returns, in order, each run's summary, or the exception that stopped that
    run (a bad folder, a diverged policy); the other runs go on. `evaluate_checkpoints` and
    `tensorboard` and `extend` as in `pgmj.training.loop.train`; each run holds its folder's lock while it
    trains, and its folder is judged holding it."""
    torch.set_num_threads(1)
    keys = {group_key(config) for config, _ in jobs}
    if len(keys) > 1:
        raise ValueError("lockstep runs one agent on one task at a time; got several (agent, task) pairs")
    results, active = [None] * len(jobs), []
    for index, (config, out) in enumerate(jobs):
        try:
            lane = Lane(config, out, evaluate_checkpoints, tensorboard, extend)
        except (ValueError, OSError) as error:
            results[index] = error
            continue
        if lane.summary is not None:
            results[index] = lane.summary
        elif lane.finished:
            results[index] = lane.finish()
        else:
            lane.index = index
            active.append(lane)
    created = list(active)
    try:
        if not active:
            return results
        first = active[0]
        T = first.agent.update_every or first.env.step_limit
        if not T:
            raise ValueError(f"lockstep pads each episode to the task's step limit, and {first.config.task} has none; "
                             "train it with --sequential")
        discrete = not hasattr(first.agent, "head") or isinstance(first.agent.head, CategoricalHead)
        size = first.env.observation_size

        stack = Stack([lane.agent for lane in active])
        learner = make_learner(stack, first.agent)
        for i, lane in enumerate(active):
            if lane.saved_optimizer and learner.optimizer is not None and learner.optimizer.state:
                learner.optimizer.load_lane(i, lane.saved_optimizer)
        actor = Actor(stack)
        observations = np.stack([lane.begin_episode() for lane in active]).astype(np.float32)
        seeds = [lane.config.seed for lane in active]
        bar = progress_bar(total=sum(lane.config.episodes for lane in active),
                           initial=sum(lane.episode for lane in active), disable=not progress, unit="ep",
                           position=position,
                           desc=f"{first.config.agent}:{first.config.preset} {first.config.task} "
                                + (f"s{seeds[0]}" if len(seeds) == 1 else
                                   f"s{min(seeds)}-{max(seeds)} ×{len(seeds)}"))
        clock = time.perf_counter()

        def optimizer_state(i):
            return (lambda: learner.optimizer.lane_state(i)) if learner.optimizer is not None else (lambda: {})

        while active:
            B = len(active)
            draw = (lambda rng: rng.random(T)) if actor.noise_shape == () else \
                (lambda rng: rng.standard_normal((T,) + actor.noise_shape))
            noise = np.stack([draw(lane.rng) for lane in active])
            action_shape = () if discrete else actor.noise_shape
            segment_obs = np.zeros((B, T, size), np.float32)
            segment_actions = np.zeros((B, T) + action_shape, np.int64 if discrete else np.float32)
            rewards = np.zeros((B, T), np.float32)
            lengths = np.zeros(B, np.int64)
            next_obs = np.zeros((B, size), np.float32)
            discounts, over = np.ones(B), np.zeros(B, bool)
            failed = {}
            stepping, t = list(range(B)), 0
            while stepping:
                env_actions, actions, finite = actor.act(observations, noise[:, t])
                still = []
                for i in stepping:
                    if not finite[i]:
                        failed[i] = PolicyDiverged("its outputs are not finite")
                        continue
                    lane = active[i]
                    segment_obs[i, t] = observations[i]
                    segment_actions[i, t] = actions[i]
                    observation, reward, discount, last = lane.env.step(env_actions[i])
                    rewards[i, t] = reward
                    lane.episode_return += reward
                    lane.length += 1
                    if last or t + 1 == T:
                        lengths[i], next_obs[i], discounts[i], over[i] = t + 1, observation, discount, last
                        if not last:
                            observations[i] = observation
                    else:
                        observations[i] = observation
                        still.append(i)
                stepping, t = still, t + 1
            if failed:  # a lane whose policy diverged leaves the batch before the update
                keep = [i for i in range(B) if i not in failed]
                for i, error in failed.items():
                    results[active[i].index] = active[i].diverged(error)
                active = [active[k] for k in keep]
                if not active:
                    break
                stack = Stack([lane.agent for lane in active])
                learner.select(keep, stack)
                actor, B = Actor(stack), len(active)
                observations, segment_obs, segment_actions, rewards, lengths, next_obs, discounts, over = (
                    a[keep] for a in (observations, segment_obs, segment_actions, rewards, lengths, next_obs,
                                      discounts, over))
            terms = learner.update(Segments(segment_obs, segment_actions, rewards, lengths, next_obs, discounts,
                                            discrete))
            finite_weights = stack.finite_rows()
            wall = time.perf_counter() - clock
            for i, lane in enumerate(active):
                if not finite_weights[i]:
                    results[lane.index] = lane.diverged("its weights are not finite after an update")
                    lane.finished = True
                    continue
                for name, value in terms[i].items():
                    lane.losses[name].append(value)
                if over[i]:
                    lane.end_episode(wall, optimizer_state(i))
                    bar.update(1)
                    if lane.finished:
                        results[lane.index] = lane.finish()
                    else:
                        observations[i] = lane.begin_episode()
            keep = [i for i, lane in enumerate(active) if not lane.finished]
            if len(keep) < len(active):
                active = [active[k] for k in keep]
                if active:
                    stack = Stack([lane.agent for lane in active])
                    learner.select(keep, stack)
                    actor = Actor(stack)
                    observations = observations[keep]
            if progress and over.any():  # refresh=False: tqdm redraws at its own pace, not every round
                solved = sum(isinstance(r, dict) and r["solved"] for r in results)
                bar.set_postfix(solved=f"{solved}/{len(jobs)}", refresh=False)
        bar.close()
        return results
    finally:  # a run that did not finish (an error escaped) lets go of its folder
        for lane in created:
            lane.release()
