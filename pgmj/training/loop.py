"""The training loop: B seeds of one agent and task in one process, one round at a time; one seed is B = 1.

    pgmj train --task cartpole/balance_v0 --agent ppo --seed 0 --episodes 1000 --out runs/ppo0

A round: the B seeds × N envs of the batch (N = `TrainConfig.envs`, 1 by
default) step as one batch (`pgmj.training.adapters.env_rows`: one
`pgmj.tasks.vector.EnvBatch` for a pgmj task, N MjData a seed, the task's rules
over arrays), one batched policy forward for all rows per step
(`pgmj.agents.stacked.ActionSampler`), each row until its next update point
(its agent's `update_every` steps, or its episode's end); then every seed's
segments go into one batched update (`pgmj.agents.seeds`). So each seed sees
exactly the sequence of (segment, update) that it would alone: a seed's metrics
do not depend on which seeds share its batch, nor on how it was run (`pgmj
train`, `pgmj compare`, `pgmj study`). A seed's episodes are numbered as they
start (its N envs in order), and each starts from `episode_seed(seed, episode)`;
an env whose episode ended starts the next after the round's update.

A run is a folder: ``config.json`` (the run's settings, the agent's
hyper-parameters that it uses and only those, and the package versions),
``checkpoint.pt`` (weights, optimiser, samplers, metrics; every
`checkpoint_every` episodes, written atomically: `--resume` and `load_policy`
need nothing else), and, when the run ends, ``metrics.csv`` (one row an
episode) and ``policy.pt`` (the weights); ``summary.json``, with the final
policy's greedy evaluation, once every seed of the batch has ended (the batch's
evaluations are played together, `finish_runs`; a run killed before that has its
summary made from its checkpoint when it is resumed). With
`TrainConfig.keep_policies` (``--keep-policies``) each checkpoint's policy is kept
too, as ``policies/episode-N.pt`` (`kept_policies`), so that a run's policy can be
chosen among them afterwards. `wall_time` is the batch's wall clock (the seeds
run together).

Randomness: torch is seeded with the seed before the agent is built; seed s's
actions are drawn from its own generator, PCG64 seeded with (s, `SAMPLER_STREAM`),
N·T numbers a round (T fixed per agent and task); episode i's start state from a
seed derived from (s, i). The generators' states are in the checkpoint, so
`--resume` continues exactly at N = 1 (a checkpoint is written at an episode's
end, where the one env starts afresh; at N > 1 the other envs' episodes under way
are not saved, and a resumed run starts them again). On CPU the same config
gives bit-identical metrics (wall_time aside).

Bad input is one sentence (ValueError) before anything is written. A policy
whose outputs or weights stop being finite ends its run with "the policy
diverged at episode N" (`PolicyDiverged`), leaving the last checkpoint, which
was finite, in place; the other seeds go on.
"""

import dataclasses
import io
import json
import math
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import torch

from pgmj.agents.policies import PolicyDiverged, spec_to_dict
from pgmj.agents.seeds import Segments, Seeds
from pgmj.agents.stacked import ActionSampler
from pgmj.training import evaluation, tensorboard_scalars
from pgmj.training.adapters import env_rows, episode_seed
from pgmj.training.config import (RUNNING_REWARD_ALPHA, criterion_met, finished_streak, fingerprint, parse_criterion,
                                  run_name)
from pgmj.training.files import RunLock, atomic_torch_save, atomic_write_bytes, atomic_write_text, versions
from pgmj.training.policy_io import load_agent_state
from pgmj.training.progress import progress_bar, progress_postfix
from pgmj.training.run_files import (build_run, finished_summary, judge_folder, metric_columns, open_run,
                                     record_episodes, run_done, run_summary, task_columns, task_values, write_metrics)

__all__ = ["train", "train_seeds", "group_key", "kept_policies"]

SAMPLER_STREAM = 0x10C5  # seed s's sampler: PCG64(SeedSequence([seed, SAMPLER_STREAM]))


# The most envs one batch of final evaluations steps (`finish_runs`): a car's env holds its own model, 1.5 MB
EVALUATION_ENVS = 128
KEPT_POLICIES = "policies"  # TrainConfig.keep_policies: OUT/policies/episode-N.pt, one a checkpoint


def kept_policy(out, episode: int) -> Path:
    return Path(out) / KEPT_POLICIES / f"episode-{episode:06d}.pt"


def kept_policies(out) -> dict[int, Path]:
    """{episode: policy file} of a run that kept its checkpoints' policies (`TrainConfig.keep_policies`)."""
    folder = Path(out) / KEPT_POLICIES
    found = {}
    for path in sorted(folder.glob("episode-*.pt")) if folder.is_dir() else ():
        number = path.stem.removeprefix("episode-")
        if number.isdigit():
            found[int(number)] = path
    return found


def group_key(config) -> tuple:
    """Seeds of one batch share the architecture, the update and the task."""
    return (config.task, config.agent, config.preset, json.dumps(config.hyper_parameters, sort_keys=True),
            config.env_wrapper, json.dumps(config.task_kwargs, sort_keys=True), config.envs)


def checked_seed_optimizer(saved: dict, agent, path) -> dict | None:
    """A checkpoint's optimiser state ({"step", name: {exp_avg, exp_avg_sq}}, as
    `pgmj.agents.optim.Optimizer.seed_state` writes it; its key is "lockstep", the engine's name until issue 23), checked against `agent`'s parameters; one sentence otherwise."""
    if "lockstep" not in saved:
        raise ValueError(f"{path}: its optimiser state is not one this training loop writes (keys "
                         f"{', '.join(map(str, saved)) or 'none'}); it is not this run's checkpoint")
    state = saved["lockstep"]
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
        if problem is None and missing and not (agent.optimizer is not None and agent.optimizer.kind == "sgd"):
            problem = f"lacks parameter {missing[0]}"
    if problem is not None:
        raise ValueError(f"{path}: its optimiser state {problem}; it is not this run's checkpoint")
    return state


def sampler_state(checkpoint: dict, path) -> dict:
    """The checkpoint's action sampler, a PCG64 state; one sentence otherwise."""
    try:
        state = json.loads(checkpoint["sampler_rng"])
        np.random.PCG64().state = state  # tried on a generator of its own
    except (TypeError, ValueError, KeyError) as error:
        raise ValueError(f"{path}: its sampler_rng is not a PCG64 state ({type(error).__name__})") from None
    return state


def check_seed_checkpoint(checkpoint: dict, agent, path):
    """`open_run`'s check of the sampler and the optimiser, before anything is written."""
    sampler_state(checkpoint, path)
    checked_seed_optimizer(checkpoint["optimizer"], agent, path)


class Episode:
    """One env's episode under way: its number among the seed's episodes, losses, and at its end its return and
    length (`rounds` adds them up over the batch's rows) and its env's ``step_info()`` (the race's laps, lap times,
    progress; {} for a task without one)."""

    __slots__ = ("index", "episode_return", "length", "losses", "info")

    def __init__(self, index: int, loss_names):
        self.index, self.episode_return, self.length = index, 0.0, 0
        self.losses = {name: [] for name in loss_names}
        self.info = {}


class SeedRun:
    """One seed's run: its folder, agent, environment, sampler and metrics.

    `writer`: a thread that writes the checkpoints the run takes on its way (`save`; serialised here, written
    atomically there), so that the batch steps on while the disk syncs; the last one, and any that is read
    back (`evaluate_checkpoints`), is written in this thread. `wait_for_writes` before anything reads the
    folder: `finish`, `diverged`, `release`."""

    def __init__(self, config, out, evaluate_checkpoints: bool = False, tensorboard=None, extend: bool = False,
                 writer: ThreadPoolExecutor | None = None):
        self.config, self.out = config, Path(out)
        self.evaluate_checkpoints = evaluate_checkpoints
        self.summary, self.lock, self.scalars = None, None, None
        self.writer, self.pending_write = writer, None
        # A new run's bad input fails before its folder is made; the folder is judged without the lock (a foreign one gets no lock file), then again holding it: that is the verdict.
        built = build_run(config, tensorboard) if judge_folder(config, self.out, extend) is None else None
        self.lock = RunLock(self.out)  # held until the run finishes or fails (`release`)
        self.lock.__enter__()
        try:
            checkpoint, stored = open_run(config, self.out, ("sampler_rng",), extend, check=check_seed_checkpoint)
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
        """The seed's state: fresh (config.json written), or the checkpoint's (checked by `open_run`)."""
        path = self.out / "checkpoint.pt"
        self.criterion = parse_criterion(config.criterion)
        self.columns = metric_columns(config, self.agent)
        self.task_columns = task_columns(config.task)  # the race's laps, lap times, ... from the env's info
        self.rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([config.seed, SAMPLER_STREAM])))
        self.rows, self.running_reward, self.solved_at, self.wall_before = [], 0.0, None, 0.0
        self.saved_optimizer = None
        if checkpoint is not None:
            load_agent_state(self.agent, checkpoint["agent"], path, f"{config.agent}:{config.preset} agent")
            self.rows = [list(row) for row in checkpoint["metrics"]]
            self.running_reward, self.solved_at = checkpoint["running_reward"], checkpoint["solved_at"]
            self.wall_before = checkpoint["wall_time"]
            self.rng.bit_generator.state = sampler_state(checkpoint, path)
            self.saved_optimizer = checked_seed_optimizer(checkpoint["optimizer"], self.agent, path)
        else:
            atomic_write_text(self.out / "config.json", json.dumps(
                {"config": dataclasses.asdict(config), "versions": versions()}, indent=2) + "\n")
        self.scalars = tensorboard_scalars.EpisodeScalars(tensorboard, run_name(config))
        self.returns = [row[1] for row in self.rows]
        self.episode = len(self.rows)
        self.started = self.episode  # episodes begun (numbered from 0; each env's in turn)
        self.episodes = {}  # env row -> its Episode under way
        self.checkpointed = len(self.rows)
        self.finished = (self.solved_at is not None and config.until_solved) or self.episode >= config.episodes

    def begin_episode(self, envs, row: int) -> np.ndarray:
        """The seed's next episode on env `row` of `envs` (`pgmj.training.adapters.env_rows`): its first
        observation."""
        episode = Episode(self.started, self.agent.LOSS_NAMES)
        self.episodes[row] = episode
        self.started += 1
        return envs.reset(row, episode_seed(self.config.seed, episode.index))

    def end_episode(self, episode, wall: float, optimizer_state):
        config = self.config
        self.episode += 1
        self.returns.append(episode.episode_return)
        alpha = RUNNING_REWARD_ALPHA
        self.running_reward = alpha * episode.episode_return + (1 - alpha) * self.running_reward
        mean100 = float(np.mean(self.returns[-100:]))
        wall_time = self.wall_before + wall
        self.rows.append([self.episode, episode.episode_return, episode.length, self.running_reward, mean100,
                          wall_time] + task_values(self.task_columns, episode.info if self.task_columns else {})
                         + [float(np.mean(episode.losses[n])) if episode.losses[n] else 0.0
                            for n in self.agent.LOSS_NAMES])
        self.scalars.write(dict(zip(self.columns, self.rows[-1])))
        if self.solved_at is None and criterion_met(self.criterion, self.running_reward, mean100, self.episode,
                                                    finished_streak=finished_streak(self.rows, self.columns)):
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
        self.wait_for_writes()  # the previous checkpoint's write, and its error if it failed
        if self.finished:
            atomic_torch_save({"format": "pgmj-policy", **state}, self.out / "policy.pt")
            write_metrics(self.out / "metrics.csv", self.columns, self.rows)
        if config.keep_policies:  # `kept_policies` lists them, by episode
            (self.out / KEPT_POLICIES).mkdir(exist_ok=True)
            atomic_torch_save({"format": "pgmj-policy", **state}, kept_policy(self.out, len(self.rows)))
        checkpoint = io.BytesIO()
        torch.save({"format": "pgmj-checkpoint", **state, "fingerprint": fingerprint(state["config"]),
                    "optimizer": {"lockstep": optimizer_state},
                    "torch_rng": torch.get_rng_state(), "metrics": self.rows,
                    "running_reward": self.running_reward, "solved_at": self.solved_at,
                    "wall_time": wall_time, "finished": self.finished,
                    "sampler_rng": json.dumps(self.rng.bit_generator.state)}, checkpoint)
        if self.writer is None or self.finished or self.evaluate_checkpoints:
            atomic_write_bytes(self.out / "checkpoint.pt", checkpoint.getvalue())
        else:
            self.pending_write = self.writer.submit(atomic_write_bytes, self.out / "checkpoint.pt",
                                                    checkpoint.getvalue())
        self.checkpointed = len(self.rows)
        if self.evaluate_checkpoints:
            result = evaluation.record_checkpoint(self.out, config, len(self.rows), source=self.out / "checkpoint.pt")
            if self.finished:  # the final policy's: `finish` reuses it rather than play the same episodes again
                self.final_evaluation = result

    def finish(self, final_evaluation: dict | None = None) -> dict:
        """summary.json, with the greedy evaluation of the final policy: `final_evaluation` where the caller
        played it (`finish_runs`, several runs' at once), else the checkpoint's or one played here."""
        rows = self.rows
        self.summary = run_summary(self.config, rows, self.solved_at,
                                           rows[-1][5] if rows else self.wall_before)
        final = final_evaluation or getattr(self, "final_evaluation", None)
        self.summary["evaluation"] = final if final is not None else evaluation.evaluate_run(self.out, self.config)
        atomic_write_text(self.out / "summary.json", json.dumps(self.summary, indent=2) + "\n")
        self.release()
        return self.summary

    def wait_for_writes(self):
        """Until the checkpoint being written is on disk; its OSError, if the write failed."""
        pending, self.pending_write = self.pending_write, None
        if pending is not None:
            pending.result()

    def release(self):
        """Closes the TensorBoard file and lets go of the run folder's lock once its writes are done (idempotent)."""
        try:
            self.wait_for_writes()
        finally:
            self._let_go()

    def _let_go(self):
        if self.scalars is not None:
            self.scalars.close()
        if self.lock is not None:
            self.lock.__exit__(None, None, None)
            self.lock = None

    def diverged(self, error) -> PolicyDiverged:
        self.wait_for_writes()
        if self.checkpointed:  # the metrics of the episodes the kept checkpoint holds, readable beside it
            write_metrics(self.out / "metrics.csv", self.columns, self.rows[:self.checkpointed])
        self.release()
        kept = f"the last good checkpoint, episode {self.checkpointed}, is kept" if self.checkpointed \
            else "no checkpoint was written"
        return PolicyDiverged(f"the policy diverged at episode {self.episode + 1} ({error}); {kept} in {self.out}")


def train(config, out, progress: bool = True, position: int | None = None, evaluate_checkpoints: bool = False,
          tensorboard=None, extend: bool = False) -> dict:
    """Trains (or resumes) the run `config` in folder `out` (`train_seeds` with one seed); returns its summary.

    `position` puts the progress bar on that terminal line (one per parallel worker); when stderr is not a
    terminal, progress is one line every >= 10 s instead (`pgmj.training.progress`). The summary holds the
    final policy's greedy evaluation (`pgmj.training.evaluation`); `evaluate_checkpoints` evaluates it at
    every checkpoint too, into ``evaluation.csv``. `tensorboard`, a folder, gets every episode's metrics as
    TensorBoard scalars. While it writes, the run holds ``out/.lock``: a second process on the same folder
    is refused with one sentence (FileExistsError). `extend`: the folder's run may have other episodes than
    `config` (``pgmj train --resume DIR --episodes N``)."""
    (result,) = train_seeds([(config, Path(out))], progress=progress, position=position,
                            evaluate_checkpoints=evaluate_checkpoints, tensorboard=tensorboard, extend=extend)
    if isinstance(result, Exception):
        raise result
    return result


def train_seeds(jobs, progress: bool = True, position: int | None = None, evaluate_checkpoints: bool = False,
                tensorboard=None, extend: bool = False, threads: int | None = None) -> list:
    """Trains (or resumes) the runs [(TrainConfig, folder)] of one `group_key` together.

    Returns, in order, each run's summary, or the exception that stopped that run (a bad folder, a diverged
    policy); the other runs go on. `evaluate_checkpoints`, `tensorboard` and `extend` as in `train`; each run
    holds its folder's lock while it trains, and its folder is judged holding it. `threads`: the physics'
    threads (`pgmj.tasks.vector.EnvBatch`; None: the CPUs this process may use; a pool of W workers gives each
    its share)."""
    torch.set_num_threads(1)
    keys = {group_key(config) for config, _ in jobs}
    if len(keys) > 1:
        raise ValueError("one batch of seeds trains one agent on one task; got several (agent, task) pairs")
    results, active = [None] * len(jobs), []
    writer = ThreadPoolExecutor(1, thread_name_prefix="pgmj-checkpoints")  # the runs' checkpoints on their way
    for index, (config, out) in enumerate(jobs):
        try:
            run = SeedRun(config, out, evaluate_checkpoints, tensorboard, extend, writer)
        except (ValueError, OSError) as error:
            results[index] = error
            continue
        if run.summary is not None:
            results[index] = run.summary
        elif run.finished:
            results[index] = run.finish()
        else:
            run.index = index
            active.append(run)
    created = list(active)
    try:
        if active:
            rounds(active, results, len(jobs), progress, position, threads)
        return results
    finally:  # a run that did not finish (an error escaped) lets go of its folder, its writes done
        failed_writes = []
        for run in created:
            try:
                run.release()
            except OSError as error:
                failed_writes.append(error)
        writer.shutdown()
        if failed_writes:
            raise failed_writes[0]


def finish_runs(runs, results):
    """`SeedRun.finish` of the runs that finished training, into `results`: the final greedy evaluations of those
    that need one are played `EVALUATION_ENVS` envs at a time (`pgmj.training.evaluation.evaluate_runs`)."""
    playing = [run for run in runs if getattr(run, "final_evaluation", None) is None]
    played = {}
    size = max(1, EVALUATION_ENVS // evaluation.EPISODES)
    for start in range(0, len(playing) if len(playing) > 1 else 0, size):
        part = playing[start:start + size]
        for run in part:
            run.wait_for_writes()
        try:
            played |= dict(zip(map(id, part), evaluation.evaluate_runs([(run.out, run.config) for run in part])))
        except PolicyDiverged:  # one policy's greedy outputs: each of these runs plays its own, the error its own
            pass
    for run in runs:
        results[run.index] = run.finish(played.get(id(run)))


def rounds(active, results, total_runs, progress, position, threads=None):
    """The rounds of the seeds `active` (SeedRuns) until every one has finished or failed, into `results`.

    Row r = b·N + n of the batch is seed b's env n (b its place in the first batch); seeds that finish or fail
    leave, and their rows stand still."""
    first = active[0]
    N = first.config.envs
    T = first.agent.update_every or first.env.step_limit
    if not T:
        raise ValueError(f"a Monte-Carlo agent's episodes are stored padded to the task's step limit, and "
                         f"{first.config.task} has none; give the task a time limit")
    discrete = not hasattr(first.agent, "head") or first.agent.head.discrete
    size = first.env.observation_size

    envs = env_rows([run.config for run in active], [run.env for run in active], N, first.env.step_limit, threads)
    seeds = Seeds([run.agent for run in active])
    for i, run in enumerate(active):
        seeds.load_seed(i, run.saved_optimizer)

    def row_sampler():
        arrays = seeds.stack.arrays  # views of the weights: each update is seen at once
        if N > 1:  # a copy, each seed's weights N times: made again after each update
            arrays = {name: np.repeat(array, N, axis=0) for name, array in arrays.items()}
        return ActionSampler(first.agent, arrays)

    sampler = row_sampler()
    rows = np.arange(len(active) * N).reshape(len(active), N)  # each active seed's rows
    observations = np.zeros((rows.size, size), np.float32)
    # each env row's episode under way: its return (float64, the rewards added in step order) and length
    episode_returns, episode_lengths = np.zeros(rows.size), np.zeros(rows.size, np.int64)
    for run, own in zip(active, rows):
        for row in own.tolist():
            observations[row] = run.begin_episode(envs, row)
    numbers = [run.config.seed for run in active]
    bar = progress_bar(total=sum(run.config.episodes for run in active),
                       initial=sum(run.episode for run in active), disable=not progress, unit="ep", position=position,
                       desc=f"{first.config.agent}:{first.config.preset} {first.config.task} "
                            + (f"s{numbers[0]}" if len(numbers) == 1 else
                               f"s{min(numbers)}-{max(numbers)} ×{len(numbers)}")
                            + (f" ×{N} envs" if N > 1 else ""))
    clock = time.perf_counter()
    finishing = []  # the runs that finished training: their summaries are written at the end, their evaluations
    # played as one batch (`finish_runs`)

    def narrow(keep):
        nonlocal seeds, sampler, rows
        seeds = seeds.select(keep)
        rows = rows[keep]
        sampler = row_sampler()

    while active:
        B = len(active)
        R = B * N
        flat = rows.reshape(R)  # the batch's rows of the active seeds, seed-major
        noise = np.stack([sampler.draw(run.rng, N * T).reshape((N, T) + sampler.noise_shape) for run in active])
        noise = noise.reshape((R, T) + sampler.noise_shape)
        action_shape = () if discrete else sampler.noise_shape
        segment_obs = np.zeros((R, T, size), np.float32)
        segment_actions = np.zeros((R, T) + action_shape, np.int64 if discrete else np.float32)
        rewards = np.zeros((R, T), np.float32)
        lengths = np.zeros(R, np.int64)
        next_obs = np.zeros((R, size), np.float32)
        discounts, over = np.ones(R), np.zeros(R, bool)
        failed = {}
        stepping, t = np.arange(R), 0  # indices into the active rows
        while len(stepping):
            env_actions, actions, finite = sampler.act(observations[flat], noise[:, t])
            if not finite[stepping].all():  # a seed whose outputs are not finite stops stepping, all its envs
                for k in stepping[~finite[stepping]].tolist():
                    failed.setdefault(k // N, PolicyDiverged("its outputs are not finite"))
                stepping = np.array([k for k in stepping.tolist() if k // N not in failed], np.intp)
                if not len(stepping):
                    break
            stepped_rows = flat[stepping]
            segment_obs[stepping, t] = observations[stepped_rows]
            segment_actions[stepping, t] = actions[stepping]
            step_actions = (env_actions[stepping] if isinstance(env_actions, np.ndarray)
                            else [env_actions[k] for k in stepping.tolist()])
            stepped, step_rewards, step_discounts, lasts = envs.step(stepped_rows, step_actions)
            rewards[stepping, t] = step_rewards
            ends = lasts | (t + 1 == T)
            episode_returns[stepped_rows] += step_rewards
            episode_lengths[stepped_rows] += 1
            observations[stepped_rows] = stepped
            done = stepping[ends]
            lengths[done], next_obs[done] = t + 1, stepped[ends]
            discounts[done], over[done] = step_discounts[ends], lasts[ends]
            stepping, t = stepping[~ends], t + 1
        if failed:  # a seed whose policy diverged leaves the batch before the update
            keep = [b for b in range(B) if b not in failed]
            for b, error in failed.items():
                results[active[b].index] = active[b].diverged(error)
            active = [active[b] for b in keep]
            if not active:
                break
            kept_rows = (np.asarray(keep)[:, None] * N + np.arange(N)).reshape(-1)
            narrow(keep)
            segment_obs, segment_actions, rewards, lengths, next_obs, discounts, over = (
                a[kept_rows] for a in (segment_obs, segment_actions, rewards, lengths, next_obs, discounts, over))
        # the agent's own update, on every seed's segments (`pgmj.agents.seeds.SeedAgent.update`)
        terms = seeds.agents[0].update(Segments(segment_obs, segment_actions, rewards, lengths, next_obs, discounts,
                                                over, envs=N))
        if N > 1:
            sampler = row_sampler()
        finite_weights = seeds.stack.finite_rows()
        wall = time.perf_counter() - clock
        ended = False
        for b, run in enumerate(active):
            if not finite_weights[b]:
                results[run.index] = run.diverged("its weights are not finite after an update")
                run.finished = True
                continue
            for n, row in enumerate(rows[b].tolist()):
                episode = run.episodes[row]
                for name, value in terms[b * N + n].items():
                    episode.losses[name].append(value)
            for n, row in enumerate(rows[b].tolist()):
                if not over[b * N + n] or run.finished:
                    continue
                ended = True
                episode = run.episodes.pop(row)
                episode.episode_return, episode.length = float(episode_returns[row]), int(episode_lengths[row])
                episode.info = envs.info(row)
                run.end_episode(episode, wall, lambda b=b: seeds.seed_state(b))
                bar.update(1)
            if run.finished:
                finishing.append(run)
                continue
            for n, row in enumerate(rows[b].tolist()):
                if over[b * N + n]:
                    observations[row] = run.begin_episode(envs, row)
                    episode_returns[row], episode_lengths[row] = 0.0, 0
        keep = [b for b, run in enumerate(active) if not run.finished]
        if len(keep) < len(active):
            active = [active[b] for b in keep]
            if active:
                narrow(keep)
        if progress and ended:  # refresh=False: tqdm redraws at its own pace, not every round
            solved = sum(isinstance(r, dict) and r["solved"] for r in results) + sum(
                run.solved_at is not None for run in finishing)
            bar.set_postfix(progress_postfix(active, solved, total_runs), refresh=False)
    bar.close()
    envs.close()
    finish_runs(finishing, results)
