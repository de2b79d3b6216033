"""CleanRL's PPO over pgmj's vector envs: ``ppo.py`` for discrete actions, ``ppo_continuous_action.py`` for boxes.

    python scripts/cleanrl_ppo.py --env-id pgmj/CartPole-v1 --num-envs 8 --total-timesteps 100000
    python scripts/cleanrl_ppo.py --env-id pgmj/F1TenthRace-v0 --num-envs 6 --num-steps 512 --learning-rate 3e-4 \
        --num-minibatches 16 --update-epochs 10 --ent-coef 0 --total-timesteps 1200000 \
        --save race.pt --evaluate race.json --curve race.csv
    python scripts/cleanrl_ppo.py ...the same... --learning-rate 1e-4 --total-timesteps 800000 --load race.pt ...

The algorithm is CleanRL's (Huang et al., "The 37 Implementation Details of PPO"), line for line: orthogonal
init, GAE, advantage normalisation, clipped surrogate and value losses, entropy bonus, global gradient clipping,
learning-rate annealing. A box action space gets ``ppo_continuous_action.py``'s agent
(`pgmj.study.race_ppo.ContinuousAgent`) and wrappers: a Gaussian with a state-independent log-std, observations
normalised by their running mean and variance and clipped to ±10, rewards scaled by the running std of the
discounted return and clipped to ±10. Changes, each for a reason:

- the envs come from ``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``
  (`pgmj.tasks.vector.TaskVectorEnv`); ``--vectorization-mode sync`` runs the same loop on Gymnasium's
  SyncVectorEnv. The race has no batched rules, so its ids always run on SyncVectorEnv, env i on the i-th track
  of ``--tracks`` (cycled; default the train split, `pgmj.tasks.race.TRAIN_TRACKS`): a policy never sees the
  test tracks it is judged on.
- episode returns are read from `gymnasium.wrappers.vector.RecordEpisodeStatistics`'s ``infos["episode"]``
  with its ``"_episode"`` mask; with next-step autoreset the step after an episode's end is a reset step, whose
  transition is masked out of the losses as CleanRL's later Gymnasium 1.x versions do.
- the Gaussian acts in [−1, 1] per axis, mapped affinely onto the env's bounds and clipped there (CleanRL clips
  in the env's units, where MuJoCo's benchmarks are ±1 anyway; the race's (a, φ) spans ±9.51 m/s² and ±0.42 rad).
- a truncated episode (the time limit; the race's last lap, which ends with discount 1) is bootstrapped:
  γ·V(final observation) is added to its last reward (Pardo et al. 2018, "Time Limits in Reinforcement
  Learning"), since the race's observation holds neither the time nor the laps driven. Discrete runs keep
  ``ppo.py``'s rule (``--bootstrap-truncated false``), so they learn as CleanRL's does.

Prints SPS as CleanRL does. Torch runs on one thread (CleanRL leaves torch's default): its networks are 64
wide, and on a small machine torch's intra-op threads contend with the envs. ``--save`` writes the agent's
state_dict (a box agent's observation statistics included, as buffers), at the end and every
``--checkpoint-every`` iterations; Ctrl-C ends training early with the agent saved (and evaluated). On the race
ids ``--evaluate`` drives the mean action greedily on every test track (`pgmj.tasks.race.TEST_TRACKS`) beside the
tuned pure pursuit (`pgmj.study.race_ppo.evaluate_race`, which the study runs on the committed policy) and writes
their laps, lap times and peak a_y as JSON, and ``--curve`` writes each training episode's progress and laps as CSV;
``--load`` starts from a saved state_dict, its observation statistics included (``--total-timesteps 0`` only
evaluates it).
"""

import argparse
import dataclasses
import functools
import json
import time
from pathlib import Path

import gymnasium
import numpy as np
import torch
from torch import nn, optim
from torch.distributions.categorical import Categorical

import pgmj  # noqa: F401  (registers the ids)
from pgmj.study.race_ppo import OBSERVATION_CLIP, ContinuousAgent, env_actions, evaluate_race, mlp, table
from pgmj.tasks.gym_ids import GYM_IDS
from pgmj.training.files import atomic_torch_save, atomic_write_text, load_torch_file

REWARD_CLIP = 10.0  # ppo_continuous_action.py's clip of the scaled reward (its observation's: OBSERVATION_CLIP)


@dataclasses.dataclass
class Args:
    env_id: str = "pgmj/CartPole-v1"
    vectorization_mode: str = "vector_entry_point"
    seed: int = 1
    total_timesteps: int = 500_000
    learning_rate: float = 2.5e-4
    num_envs: int = 4
    num_steps: int = 128
    anneal_lr: bool = True
    gamma: float = 0.99
    gae_lambda: float = 0.95
    num_minibatches: int = 4
    update_epochs: int = 4
    norm_adv: bool = True
    clip_coef: float = 0.2
    clip_vloss: bool = True
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    torch_deterministic: bool = True
    bootstrap_truncated: bool | None = None  # None: for box actions (see the module doc)
    tracks: str = "train"  # the race's: train, test, seeds:A-B, or RACE_TRACKS names joined by commas
    save: str = ""  # a path for the trained agent's state_dict
    load: str = ""  # a state_dict to start from
    evaluate: str = ""  # the race's: a JSON path for the greedy laps on the test tracks
    eval_seeds: int = 1  # starts per test track (reset seeds 0, 1, ...)
    curve: str = ""  # the race's: a CSV path for each training episode's progress and laps
    checkpoint_every: int = 0  # iterations between writes of --save and --curve during training (0: at the end)


def parse_args(argv=None) -> Args:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for field in dataclasses.fields(Args):
        flag = "--" + field.name.replace("_", "-")
        if field.type in (bool, bool | None):
            parser.add_argument(flag, type=lambda s: s.lower() in ("1", "true", "yes"), default=field.default)
        else:
            parser.add_argument(flag, type=field.type, default=field.default)
    return Args(**vars(parser.parse_args(argv)))


class Agent(nn.Module):
    """ppo.py's: a categorical policy and a value, on the raw observation."""

    def __init__(self, envs):
        super().__init__()
        size = int(np.prod(envs.single_observation_space.shape))
        self.critic = mlp(size, 1, std=1.0)
        self.actor = mlp(size, envs.single_action_space.n, std=0.01)

    def get_value(self, x):
        return self.critic(x)

    def get_action_and_value(self, x, action=None):
        probs = Categorical(logits=self.actor(x))
        if action is None:
            action = probs.sample()
        return action, probs.log_prob(action), probs.entropy(), self.critic(x)


def race_tracks(tracks: str) -> tuple:
    """``--tracks``: the train or test split, benchmark names joined by commas, or ``seeds:A-B``, the tracks that
    `pgmj.tasks.track.generated_centreline` makes from seeds A to B (no test track's among them)."""
    from pgmj.tasks.race import RACE_TRACKS, TEST_TRACKS, TRAIN_TRACKS

    if tracks in ("train", "test"):
        return TRAIN_TRACKS if tracks == "train" else TEST_TRACKS
    if tracks.startswith("seeds:"):
        first, _, last = tracks[len("seeds:"):].partition("-")
        if not (first.isdigit() and last.isdigit() and int(first) <= int(last)):
            raise SystemExit(f"--tracks seeds:A-B needs two integers A <= B, got {tracks!r}")
        seeds = tuple(range(int(first), int(last) + 1))
        held_out = sorted(set(seeds) & {RACE_TRACKS[name] for name in TEST_TRACKS})
        if held_out:
            raise SystemExit(f"--tracks {tracks} holds the test tracks' seeds {held_out}")
        return seeds
    names = tuple(name for name in tracks.split(",") if name)
    unknown = [name for name in names if name not in RACE_TRACKS]
    if unknown or not names:
        raise SystemExit(f"--tracks must be train, test, seeds:A-B or names of {', '.join(RACE_TRACKS)},"
                         f" got {tracks!r}")
    return names


def is_race(env_id: str) -> bool:
    return env_id in GYM_IDS and GYM_IDS[env_id][1] == "race"


def make_envs(args: Args):
    """The vector env (with its episode statistics, and ppo_continuous_action.py's normalisers for a box) and,
    per env, its race track (None off the race)."""
    if is_race(args.env_id):
        tracks = race_tracks(args.tracks)
        names = [tracks[i % len(tracks)] for i in range(args.num_envs)]
        envs = gymnasium.vector.SyncVectorEnv([functools.partial(gymnasium.make, args.env_id, track=name)
                                               for name in names])
    else:
        names = [None] * args.num_envs
        envs = gymnasium.make_vec(args.env_id, num_envs=args.num_envs, vectorization_mode=args.vectorization_mode)
    envs = gymnasium.wrappers.vector.RecordEpisodeStatistics(envs)
    if isinstance(envs.single_action_space, gymnasium.spaces.Box):
        envs = gymnasium.wrappers.vector.NormalizeObservation(envs)
        envs = gymnasium.wrappers.vector.TransformObservation(
            envs, lambda obs: np.clip(obs, -OBSERVATION_CLIP, OBSERVATION_CLIP))
        envs = gymnasium.wrappers.vector.NormalizeReward(envs, gamma=args.gamma)
        envs = gymnasium.wrappers.vector.TransformReward(envs, lambda r: np.clip(r, -REWARD_CLIP, REWARD_CLIP))
    elif not isinstance(envs.single_action_space, gymnasium.spaces.Discrete):
        raise SystemExit(f"{args.env_id}: this PPO is for Discrete or Box actions; its action space is "
                         f"{envs.single_action_space}")
    return envs, names


def observation_normaliser(envs):
    while not isinstance(envs, gymnasium.wrappers.vector.NormalizeObservation):
        envs = envs.env
    return envs.obs_rms


def keep_statistics(agent, envs):
    """The observation normaliser's running mean and variance into the agent's buffers, for `ContinuousAgent.greedy`."""
    statistics = observation_normaliser(envs)
    agent.obs_mean.copy_(torch.as_tensor(statistics.mean, dtype=torch.float64))
    agent.obs_var.copy_(torch.as_tensor(statistics.var, dtype=torch.float64))
    agent.obs_count.fill_(float(statistics.count))


def resume_statistics(agent, envs):
    """A loaded agent's statistics into the normaliser, so that training goes on from them (the reward scale's
    are not saved: it re-estimates them within its first episodes)."""
    statistics = observation_normaliser(envs)
    statistics.mean, statistics.var = agent.obs_mean.numpy().copy(), agent.obs_var.numpy().copy()
    statistics.count = float(agent.obs_count)


def write_outputs(args, agent, envs, episodes, continuous):
    """``--save`` (the state_dict, with the observation statistics of now) and ``--curve``, each written atomically."""
    if continuous and (args.total_timesteps or not args.load):
        keep_statistics(agent, envs)
    if args.save:
        atomic_torch_save(agent.state_dict(), Path(args.save))
    if args.curve:
        header = "global_step,env,track,return,length,progress_m,laps,off_track\n"
        atomic_write_text(Path(args.curve), header + "".join(",".join(map(str, e)) + "\n" for e in episodes))


def main(argv=None):
    args = parse_args(argv)
    batch_size = args.num_envs * args.num_steps
    minibatch_size = batch_size // args.num_minibatches
    num_iterations = args.total_timesteps // batch_size
    if (args.evaluate or args.curve) and not is_race(args.env_id):
        raise SystemExit(f"--evaluate and --curve are for the race ids; {args.env_id} is not one")
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    torch.backends.cudnn.deterministic = args.torch_deterministic
    torch.set_num_threads(1)  # 64-wide layers: torch's intra-op threads only contend with the envs' (and cost 10x)
    device = torch.device("cpu")

    envs, tracks = make_envs(args)
    continuous = isinstance(envs.single_action_space, gymnasium.spaces.Box)
    bootstrap = continuous if args.bootstrap_truncated is None else args.bootstrap_truncated
    print(f"{args.env_id}: {type(envs.unwrapped).__name__} of {args.num_envs} envs"
          + (f" on {', '.join(map(str, dict.fromkeys(tracks)))}" if tracks[0] is not None else ""))

    if continuous:
        agent = ContinuousAgent(int(np.prod(envs.single_observation_space.shape)),
                                int(np.prod(envs.single_action_space.shape))).to(device)
    else:
        agent = Agent(envs).to(device)
    if args.load:
        try:
            agent.load_state_dict(load_torch_file(args.load))  # torch.load(weights_only=True), one sentence if bad
        except (ValueError, FileNotFoundError, RuntimeError, TypeError) as error:
            raise SystemExit(f"--load {args.load}: {str(error).splitlines()[0]}") from None
        if continuous:
            resume_statistics(agent, envs)
    optimizer = optim.Adam(agent.parameters(), lr=args.learning_rate, eps=1e-5)

    obs = torch.zeros((args.num_steps, args.num_envs) + envs.single_observation_space.shape).to(device)
    actions = torch.zeros((args.num_steps, args.num_envs) + envs.single_action_space.shape).to(device)
    logprobs = torch.zeros((args.num_steps, args.num_envs)).to(device)
    rewards = torch.zeros((args.num_steps, args.num_envs)).to(device)
    dones = torch.zeros((args.num_steps, args.num_envs)).to(device)
    values = torch.zeros((args.num_steps, args.num_envs)).to(device)
    valid = torch.ones((args.num_steps, args.num_envs)).to(device)  # 0 on next-step autoreset steps

    global_step, returns, episodes = 0, [], []
    start_time = time.time()
    next_obs, _ = envs.reset(seed=args.seed)
    next_obs = torch.Tensor(next_obs).to(device)
    next_done = torch.zeros(args.num_envs).to(device)
    try:  # Ctrl-C (SIGINT) ends training early: the agent as it is then is saved and evaluated
        for iteration in range(1, num_iterations + 1):
            if args.anneal_lr:
                optimizer.param_groups[0]["lr"] = (1.0 - (iteration - 1.0) / num_iterations) * args.learning_rate
            for step in range(0, args.num_steps):
                global_step += args.num_envs
                obs[step] = next_obs
                valid[step] = 1.0 - next_done  # the env resets on this step: its transition is not one
                dones[step] = next_done
                with torch.no_grad():
                    action, logprob, _, value = agent.get_action_and_value(next_obs)
                    values[step] = value.flatten()
                actions[step] = action
                logprobs[step] = logprob
                next_obs, reward, terminations, truncations, infos = envs.step(
                    env_actions(action.cpu().numpy(), envs.single_action_space))
                next_done = np.logical_or(terminations, truncations)
                rewards[step] = torch.tensor(reward).to(device).view(-1)
                next_obs, next_done = torch.Tensor(next_obs).to(device), torch.Tensor(next_done).to(device)
                cut = torch.as_tensor(truncations & ~terminations)
                if bootstrap and cut.any():  # the final observation's value, since no state shows the time left
                    with torch.no_grad():
                        rewards[step] += args.gamma * agent.get_value(next_obs).flatten() * cut
                if "episode" in infos:
                    for i in np.flatnonzero(infos["_episode"]):
                        returns.append(float(infos["episode"]["r"][i]))
                        print(f"global_step={global_step}, episodic_return={returns[-1]:.1f}")
                        if tracks[i] is not None:
                            episodes.append((global_step, i, tracks[i], returns[-1], int(infos["episode"]["l"][i]),
                                             float(infos["progress"][i]), int(infos["laps"][i]),
                                             bool(infos["off_track"][i])))

            with torch.no_grad():
                next_value = agent.get_value(next_obs).reshape(1, -1)
                advantages = torch.zeros_like(rewards).to(device)
                lastgaelam = 0
                for t in reversed(range(args.num_steps)):
                    if t == args.num_steps - 1:
                        nextnonterminal, nextvalues = 1.0 - next_done, next_value
                    else:
                        nextnonterminal, nextvalues = 1.0 - dones[t + 1], values[t + 1]
                    delta = rewards[t] + args.gamma * nextvalues * nextnonterminal - values[t]
                    advantages[t] = lastgaelam = delta + args.gamma * args.gae_lambda * nextnonterminal * lastgaelam
                returns_ = advantages + values

            b_obs = obs.reshape((-1,) + envs.single_observation_space.shape)
            b_logprobs, b_actions = logprobs.reshape(-1), actions.reshape((-1,) + envs.single_action_space.shape)
            b_actions = b_actions if continuous else b_actions.long()
            b_advantages, b_returns, b_values = advantages.reshape(-1), returns_.reshape(-1), values.reshape(-1)
            b_valid = valid.reshape(-1)
            b_inds = np.arange(batch_size)
            for _ in range(args.update_epochs):
                np.random.shuffle(b_inds)
                for start in range(0, batch_size, minibatch_size):
                    mb_inds = b_inds[start:start + minibatch_size]
                    mask = b_valid[mb_inds]
                    count = mask.sum().clamp(min=1.0)
                    _, newlogprob, entropy, newvalue = agent.get_action_and_value(b_obs[mb_inds], b_actions[mb_inds])
                    ratio = (newlogprob - b_logprobs[mb_inds]).exp()
                    mb_advantages = b_advantages[mb_inds]
                    if args.norm_adv:
                        mb_advantages = (mb_advantages - mb_advantages.mean()) / (mb_advantages.std() + 1e-8)
                    pg_loss = (torch.max(-mb_advantages * ratio,
                                         -mb_advantages * torch.clamp(ratio, 1 - args.clip_coef, 1 + args.clip_coef))
                               * mask).sum() / count
                    newvalue = newvalue.view(-1)
                    if args.clip_vloss:
                        v_clipped = b_values[mb_inds] + torch.clamp(newvalue - b_values[mb_inds], -args.clip_coef,
                                                                    args.clip_coef)
                        v_loss = 0.5 * (torch.max((newvalue - b_returns[mb_inds]) ** 2,
                                                  (v_clipped - b_returns[mb_inds]) ** 2) * mask).sum() / count
                    else:
                        v_loss = 0.5 * (((newvalue - b_returns[mb_inds]) ** 2) * mask).sum() / count
                    loss = pg_loss - args.ent_coef * (entropy * mask).sum() / count + v_loss * args.vf_coef
                    optimizer.zero_grad()
                    loss.backward()
                    nn.utils.clip_grad_norm_(agent.parameters(), args.max_grad_norm)
                    optimizer.step()
            print(f"SPS: {int(global_step / (time.time() - start_time))}")
            if episodes:
                recent = episodes[-2 * args.num_envs:]
                print(f"iteration {iteration}, step {global_step}: {len(episodes)} episodes; the last {len(recent)}: "
                      f"progress {np.mean([e[5] for e in recent]):.1f} m, laps {np.mean([e[6] for e in recent]):.2f}, "
                      f"off track {np.mean([e[7] for e in recent]):.2f}")
            if args.checkpoint_every and iteration % args.checkpoint_every == 0:
                write_outputs(args, agent, envs, episodes, continuous)
    except KeyboardInterrupt:
        print(f"interrupted at step {global_step}")
    wall = time.time() - start_time
    write_outputs(args, agent, envs, episodes, continuous)
    envs.close()
    recent = returns[-20:]
    print(f"{global_step} steps in {wall:.1f} s; "
          f"mean episodic return of the last {len(recent)} episodes: {np.mean(recent) if recent else float('nan'):.1f}")
    if args.evaluate:
        result = evaluate_race(agent, args.env_id, args.eval_seeds)
        print("\n" + "\n".join(table(result)))
        atomic_write_text(Path(args.evaluate), json.dumps({"steps": global_step, "wall_s": wall, **result}, indent=1))


if __name__ == "__main__":
    main()
