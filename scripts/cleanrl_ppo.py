"""CleanRL's ``ppo.py`` over a pgmj Gymnasium id: an example of pgmj's ids in a CleanRL user's own script.

    python scripts/cleanrl_ppo.py --env-id pgmj/CartPole-v1 --num-envs 8 --total-timesteps 100000
    python scripts/cleanrl_ppo.py --env-id pgmj/F1TenthLane-v0 --vectorization-mode sync

It imports nothing of pgmj but the registration of its ids (``import pgmj``): pgmj's own PPO, which trains every
task and the race (``pgmj train --agent ppo:race``), is `pgmj.agents.ppo`. The algorithm is CleanRL's ppo.py
(discrete actions; Huang et al., "The 37 Implementation Details of PPO") line for line: orthogonal init, GAE,
advantage normalisation, clipped surrogate and value losses, entropy bonus, global gradient clipping,
learning-rate annealing. The envs come from ``gymnasium.make_vec(..., vectorization_mode=...)``: pgmj's own
vector env by default (``vector_entry_point``), Gymnasium's SyncVectorEnv with ``sync``; with next-step
autoreset the step after an episode's end is a reset step, whose transition is masked out of the losses as
CleanRL's Gymnasium 1.x versions do. Torch runs on one thread: its networks are 64 wide. Prints SPS as CleanRL
does.
"""

import argparse
import dataclasses
import time

import gymnasium
import numpy as np
import torch
from torch import nn, optim
from torch.distributions.categorical import Categorical

import pgmj  # noqa: F401  (registers the ids)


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


def parse_args(argv=None) -> Args:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for field in dataclasses.fields(Args):
        flag = "--" + field.name.replace("_", "-")
        if field.type is bool:
            parser.add_argument(flag, type=lambda s: s.lower() in ("1", "true", "yes"), default=field.default)
        else:
            parser.add_argument(flag, type=field.type, default=field.default)
    return Args(**vars(parser.parse_args(argv)))


def layer_init(layer, std=np.sqrt(2), bias_const=0.0):
    torch.nn.init.orthogonal_(layer.weight, std)
    torch.nn.init.constant_(layer.bias, bias_const)
    return layer


class Agent(nn.Module):
    def __init__(self, envs):
        super().__init__()
        size = int(np.prod(envs.single_observation_space.shape))
        self.critic = nn.Sequential(layer_init(nn.Linear(size, 64)), nn.Tanh(), layer_init(nn.Linear(64, 64)),
                                    nn.Tanh(), layer_init(nn.Linear(64, 1), std=1.0))
        self.actor = nn.Sequential(layer_init(nn.Linear(size, 64)), nn.Tanh(), layer_init(nn.Linear(64, 64)),
                                   nn.Tanh(), layer_init(nn.Linear(64, envs.single_action_space.n), std=0.01))

    def get_value(self, x):
        return self.critic(x)

    def get_action_and_value(self, x, action=None):
        probs = Categorical(logits=self.actor(x))
        if action is None:
            action = probs.sample()
        return action, probs.log_prob(action), probs.entropy(), self.critic(x)


def main(argv=None):
    args = parse_args(argv)
    batch_size = args.num_envs * args.num_steps
    minibatch_size = batch_size // args.num_minibatches
    num_iterations = args.total_timesteps // batch_size
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    torch.set_num_threads(1)

    envs = gymnasium.make_vec(args.env_id, num_envs=args.num_envs, vectorization_mode=args.vectorization_mode)
    envs = gymnasium.wrappers.vector.RecordEpisodeStatistics(envs)
    if not isinstance(envs.single_action_space, gymnasium.spaces.Discrete):
        raise SystemExit(f"{args.env_id}: CleanRL's ppo.py is for Discrete actions; its action space is "
                         f"{envs.single_action_space} (pgmj train --agent ppo trains every task)")
    agent = Agent(envs)
    optimizer = optim.Adam(agent.parameters(), lr=args.learning_rate, eps=1e-5)

    obs = torch.zeros((args.num_steps, args.num_envs) + envs.single_observation_space.shape)
    actions = torch.zeros((args.num_steps, args.num_envs) + envs.single_action_space.shape)
    logprobs, rewards, dones, values = (torch.zeros((args.num_steps, args.num_envs)) for _ in range(4))
    valid = torch.ones((args.num_steps, args.num_envs))  # 0 on next-step autoreset steps

    global_step, start_time = 0, time.time()
    next_obs, _ = envs.reset(seed=args.seed)
    next_obs, next_done = torch.Tensor(next_obs), torch.zeros(args.num_envs)
    for iteration in range(1, num_iterations + 1):
        if args.anneal_lr:
            optimizer.param_groups[0]["lr"] = (1.0 - (iteration - 1.0) / num_iterations) * args.learning_rate
        for step in range(args.num_steps):
            global_step += args.num_envs
            obs[step], dones[step], valid[step] = next_obs, next_done, 1.0 - next_done
            with torch.no_grad():
                action, logprob, _, value = agent.get_action_and_value(next_obs)
                values[step] = value.flatten()
            actions[step], logprobs[step] = action, logprob
            next_obs, reward, terminations, truncations, infos = envs.step(action.numpy())
            rewards[step] = torch.tensor(reward).view(-1)
            next_obs, next_done = torch.Tensor(next_obs), torch.Tensor(np.logical_or(terminations, truncations))
            if "episode" in infos:
                for i in np.flatnonzero(infos["_episode"]):
                    print(f"global_step={global_step}, episodic_return={float(infos['episode']['r'][i]):.1f}")

        with torch.no_grad():
            next_value = agent.get_value(next_obs).reshape(1, -1)
            advantages = torch.zeros_like(rewards)
            lastgaelam = 0
            for t in reversed(range(args.num_steps)):
                if t == args.num_steps - 1:
                    nextnonterminal, nextvalues = 1.0 - next_done, next_value
                else:
                    nextnonterminal, nextvalues = 1.0 - dones[t + 1], values[t + 1]
                delta = rewards[t] + args.gamma * nextvalues * nextnonterminal - values[t]
                advantages[t] = lastgaelam = delta + args.gamma * args.gae_lambda * nextnonterminal * lastgaelam
            returns = advantages + values

        b_obs = obs.reshape((-1,) + envs.single_observation_space.shape)
        b_logprobs, b_actions = logprobs.reshape(-1), actions.reshape(-1).long()
        b_advantages, b_returns, b_values, b_valid = (x.reshape(-1) for x in (advantages, returns, values, valid))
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
    envs.close()


if __name__ == "__main__":
    main()
