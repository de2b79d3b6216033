"""Each agent's loss and full gradient on a fixed tiny episode, against an independent formula written here.

The references mirror the papers' and the seed's listings step by step with
explicit torch ops in float64 (per-step loops, Python-loop returns and GAE,
hand-written Huber and softmax), never the agents' code. Everything matches
to 1e-6 (measured: about 1e-15). A sign-flipped policy gradient fails the same
check, and the seed's numpy Monte-Carlo listing, transcribed here, gives the
`linear-reinforce:as-written` parameter trajectory to 1e-12.
"""

import math

import numpy as np
import pytest
import torch
from dm_env import specs

from pgmj.agents import make_agent
from pgmj.agents.keras import KerasAdam, glorot_uniform_
from pgmj.agents.policies import Batch
from pgmj.training.config import TrainConfig

TOLERANCE = 1e-6
T = 12  # steps in the fixed episode


def fixed_episode(seed=0, steps=T, discrete=True, last_discount=0.0):
    rng = np.random.default_rng(seed)
    observations = rng.normal(size=(steps, 4)).astype(np.float32)
    actions = [torch.tensor(int(a)) for a in rng.integers(0, 2, steps)] if discrete else \
        [torch.tensor(rng.normal(size=1)) for _ in range(steps)]
    rewards = rng.uniform(0.5, 1.5, steps)
    batch = Batch(observations, actions, rewards, rng.normal(size=4), last_discount, True)
    batch.observations, batch.rewards = batch.observations.double(), batch.rewards.double()
    batch.next_observation = batch.next_observation.double()
    if not discrete:
        batch.actions = batch.actions.double()
    return batch


def build(agent, discrete=True, seed=0):
    torch.manual_seed(seed)
    config = TrainConfig(agent=agent)
    spec = specs.DiscreteArray(2) if discrete else specs.BoundedArray((1,), np.float64, -10, 10)
    model = make_agent(config.agent, config.agent_config, 4, spec).double()
    with torch.no_grad():  # weights large enough that every term matters (relu units on and off, Huber both sides)
        for parameter in model.parameters():
            parameter.add_(0.3 * torch.randn_like(parameter))
    return model, config.agent_config


def gradients(loss, parameters):
    return [g for g in torch.autograd.grad(loss, parameters, allow_unused=False)]


def relative_error(ours, reference):
    ours = torch.cat([g.reshape(-1) for g in ours])
    reference = torch.cat([g.reshape(-1) for g in reference])
    return float((ours - reference).norm() / reference.norm())


def assert_matches(agent_loss, agent_grads, reference_loss, reference_grads):
    agent_loss, reference_loss = float(agent_loss.detach()), float(reference_loss.detach())
    assert abs(agent_loss - reference_loss) <= TOLERANCE * max(1.0, abs(reference_loss))
    for ours, theirs in zip(agent_grads, reference_grads):
        assert ours.shape == theirs.shape
        assert float((ours - theirs).abs().max()) <= TOLERANCE, float((ours - theirs).abs().max())


def python_returns(rewards, gamma):
    """The Keras listing's loop: discounted_sum = r + gamma * discounted_sum, inserted at the front."""
    returns, discounted_sum = [], 0.0
    for r in list(rewards)[::-1]:
        discounted_sum = r + gamma * discounted_sum
        returns.insert(0, discounted_sum)
    return returns


def keras_normalise(returns):
    returns = np.array(returns)
    return ((returns - np.mean(returns)) / (np.std(returns) + np.finfo(np.float32).eps.item())).tolist()


def huber(y_true, y_pred, delta=1.0):
    error = y_pred - y_true
    return 0.5 * error ** 2 if abs(float(error.detach())) <= delta else delta * (abs(error) - 0.5 * delta)


def python_gae(rewards, values, bootstrap, gamma, lam):
    advantages, running = [0.0] * len(rewards), 0.0
    for t in reversed(range(len(rewards))):
        next_value = bootstrap if t == len(rewards) - 1 else values[t + 1]
        delta = rewards[t] + gamma * next_value - values[t]
        running = delta + gamma * lam * running
        advantages[t] = running
    return advantages


def log_softmax_prob(logits, action):
    """log of the softmax output, as Keras's tf.math.log(action_probs[0, action])."""
    probs = torch.exp(logits) / torch.exp(logits).sum()
    return torch.log(probs[action])


# ---------------------------------------------------------------------------------------------------------------------
# actor-critic:paper against the Keras listing
# ---------------------------------------------------------------------------------------------------------------------

def keras_actor_critic_loss(weights, batch, gamma=0.99):
    """The seed's listing: per step model(state) -> (softmax probs, value); then the episode's loss."""
    w1, b1, wa, ba, wv, bv = weights
    log_probs, values = [], []
    for state, action in zip(batch.observations, batch.actions):
        common = torch.relu(w1 @ state + b1)
        log_probs.append(log_softmax_prob(wa @ common + ba, int(action)))
        values.append((wv @ common + bv)[0])
    returns = keras_normalise(python_returns(batch.rewards.tolist(), gamma))
    actor_losses, critic_losses = [], []
    for log_prob, value, ret in zip(log_probs, values, returns):
        diff = ret - value
        actor_losses.append(-log_prob * diff)
        critic_losses.append(huber(value, torch.tensor(ret, dtype=torch.float64)))
    return sum(actor_losses) + sum(critic_losses)


def actor_critic_weights(model):
    return [model.actor_trunk[0].weight, model.actor_trunk[0].bias, model.head.logits.weight,
            model.head.logits.bias, model.value.weight, model.value.bias]


def test_actor_critic_paper_loss_and_full_gradient_match_the_keras_listing():
    model, _ = build("actor-critic:paper")
    batch = fixed_episode()
    weights = actor_critic_weights(model)
    assert {id(p) for p in weights} == {id(p) for p in model.parameters()}  # every weight is checked
    loss, _ = model.loss(batch)
    reference = keras_actor_critic_loss(weights, batch)
    assert_matches(loss, gradients(loss, weights), reference, gradients(reference, weights))


def test_the_keras_actor_term_trains_the_critic_so_detaching_the_value_changes_the_gradient():
    model, _ = build("actor-critic:paper")
    batch = fixed_episode()
    weights = actor_critic_weights(model)
    reference = gradients(keras_actor_critic_loss(weights, batch), weights)
    model.config.value_in_actor_loss = False
    detached, _ = model.loss(batch)
    assert relative_error(gradients(detached, weights), reference) > 0.05


# ---------------------------------------------------------------------------------------------------------------------
# REINFORCE (paper: normalised returns, summed; baseline: learned V, mean-reduced)
# ---------------------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("preset", ["paper", "baseline"])
def test_reinforce_loss_and_full_gradient_match_the_monte_carlo_policy_gradient(preset):
    model, config = build(f"reinforce:{preset}")
    batch = fixed_episode(1)
    parameters = list(model.parameters())
    returns = python_returns(batch.rewards.tolist(), config.gamma)
    returns = keras_normalise(returns) if config.normalise_returns else returns
    policy_terms, value_terms = [], []
    w1, b1, wa, ba = model.trunk[0].weight, model.trunk[0].bias, model.head.logits.weight, model.head.logits.bias
    for state, action, g in zip(batch.observations, batch.actions, returns):
        log_prob = log_softmax_prob(wa @ torch.relu(w1 @ state + b1) + ba, int(action))
        baseline = 0.0
        if config.baseline == "value":
            critic_hidden, critic_out = model.critic[0][0], model.critic[1]
            value = (critic_out.weight @ torch.relu(critic_hidden.weight @ state + critic_hidden.bias)
                     + critic_out.bias)[0]
            baseline = value.detach()
            value_terms.append((g - value) ** 2)
        policy_terms.append(-log_prob * (g - baseline))
    mean = (lambda terms: sum(terms) / len(terms)) if config.loss_reduction == "mean" else sum
    reference = mean(policy_terms) + (config.value_coef * mean(value_terms) if value_terms else 0.0)
    loss, _ = model.loss(batch)
    assert_matches(loss, gradients(loss, parameters), reference, gradients(reference, parameters))


# ---------------------------------------------------------------------------------------------------------------------
# A2C (actor-critic:tuned) and PPO
# ---------------------------------------------------------------------------------------------------------------------

def tanh_mlp_out(layer, out, state):
    return out.weight @ torch.tanh(layer.weight @ state + layer.bias) + out.bias


@pytest.mark.parametrize("last_discount", [0.0, 1.0])  # terminated (V(s_T) = 0) or cut (bootstrap V(s_T))
def test_a2c_loss_and_full_gradient_match_gae_advantage_actor_critic(last_discount):
    model, config = build("actor-critic:tuned")
    batch = fixed_episode(2, last_discount=last_discount)
    parameters = list(model.parameters())

    def value(state):
        return tanh_mlp_out(model.critic_trunk[0], model.value, state)[0]

    values = [float(value(s)) for s in batch.observations]
    bootstrap = float(value(batch.next_observation)) if last_discount else 0.0
    advantages = python_gae(batch.rewards.tolist(), values, bootstrap, config.gamma, config.gae_lambda)
    policy_terms, value_terms = [], []
    for state, action, advantage, old_value in zip(batch.observations, batch.actions, advantages, values):
        logits = tanh_mlp_out(model.actor_trunk[0], model.head.logits, state)
        policy_terms.append(-log_softmax_prob(logits, int(action)) * advantage)
        value_terms.append((value(state) - (advantage + old_value)) ** 2)
    reference = sum(policy_terms) / T + config.value_coef * sum(value_terms) / T
    loss, _ = model.loss(batch)
    assert_matches(loss, gradients(loss, parameters), reference, gradients(reference, parameters))


@pytest.mark.parametrize("discrete", [True, False])
def test_ppo_targets_loss_and_full_gradient_match_the_clipped_surrogate(discrete):
    model, config = build("ppo", discrete=discrete)
    batch = fixed_episode(3, discrete=discrete, last_discount=1.0)
    parameters = list(model.parameters())

    def value(state):
        return tanh_mlp_out(model.critic_trunk[0], model.value, state)[0]

    def log_prob(state, action):
        if discrete:
            return log_softmax_prob(tanh_mlp_out(model.actor_trunk[0], model.head.logits, state), int(action))
        mean, log_std = tanh_mlp_out(model.actor_trunk[0], model.head.mean, state)[0], model.head.log_std[0]
        return -0.5 * ((action[0] - mean) / torch.exp(log_std)) ** 2 - log_std - 0.5 * math.log(2 * math.pi)

    values = [float(value(s)) for s in batch.observations]
    advantages = python_gae(batch.rewards.tolist(), values, float(value(batch.next_observation)), config.gamma,
                            config.gae_lambda)
    ours_advantages, ours_targets, ours_old = model.targets(batch)
    np.testing.assert_allclose(ours_advantages.numpy(), advantages, atol=1e-12)
    np.testing.assert_allclose(ours_targets.numpy(), np.add(advantages, values), atol=1e-12)
    # old log-probabilities shifted so that some ratios leave [1 − ε, 1 + ε] and the clip is exercised
    old = ours_old.detach() + torch.linspace(-0.5, 0.5, T, dtype=torch.float64)
    eps = config.clip_ratio
    policy_terms, value_terms, clipped = [], [], 0
    for t, (state, action) in enumerate(zip(batch.observations, batch.actions)):
        ratio = torch.exp(log_prob(state, action) - old[t])
        clipped += not (1 - eps <= float(ratio) <= 1 + eps)
        policy_terms.append(-torch.min(ratio * advantages[t], torch.clamp(ratio, 1 - eps, 1 + eps) * advantages[t]))
        value_terms.append((value(state) - (advantages[t] + values[t])) ** 2)
    assert clipped > 0
    reference = sum(policy_terms) / T + config.value_coef * sum(value_terms) / T
    loss, _ = model.loss(batch, ours_advantages, ours_targets, old)
    assert_matches(loss, gradients(loss, parameters), reference, gradients(reference, parameters))


# ---------------------------------------------------------------------------------------------------------------------
# A sign-flipped policy gradient fails the check
# ---------------------------------------------------------------------------------------------------------------------

def test_a_sign_flipped_policy_gradient_fails_the_gradient_check():
    model, _ = build("actor-critic:paper")
    batch = fixed_episode()
    weights = actor_critic_weights(model)
    reference = keras_actor_critic_loss(weights, batch)
    original = model.head.log_prob
    model.head.log_prob = lambda distribution, actions: -original(distribution, actions)  # ascent turned to descent
    flipped, _ = model.loss(batch)
    with pytest.raises(AssertionError):
        assert_matches(flipped, gradients(flipped, weights), reference, gradients(reference, weights))


# ---------------------------------------------------------------------------------------------------------------------
# The Keras defaults
# ---------------------------------------------------------------------------------------------------------------------

def test_keras_adam_follows_kerass_update_with_epsilon_outside_the_bias_correction():
    torch.manual_seed(0)
    parameter = torch.nn.Parameter(torch.randn(5, dtype=torch.float64))
    optimizer = KerasAdam([parameter], lr=0.01, eps=1e-7)
    theta, m, v = parameter.detach().numpy().copy(), np.zeros(5), np.zeros(5)
    rng = np.random.default_rng(0)
    for t in range(1, 6):
        g = rng.normal(size=5) * 10.0 ** -t  # small gradients, where ε's placement matters
        parameter.grad = torch.from_numpy(g.copy())
        optimizer.step()
        m = 0.9 * m + 0.1 * g
        v = 0.999 * v + 0.001 * g * g
        theta = theta - 0.01 * math.sqrt(1 - 0.999 ** t) / (1 - 0.9 ** t) * m / (np.sqrt(v) + 1e-7)
        np.testing.assert_allclose(parameter.detach().numpy(), theta, rtol=0, atol=1e-15)


def test_keras_dense_defaults_are_glorot_uniform_kernels_and_zero_biases():
    torch.manual_seed(0)
    layer = glorot_uniform_(torch.nn.Linear(4, 128))
    limit = math.sqrt(6 / (4 + 128))
    assert abs(limit - 0.213) < 1e-3 and float(layer.weight.abs().max()) <= limit
    assert float(layer.weight.abs().max()) > 0.95 * limit and torch.all(layer.bias == 0)
    model, _ = build("actor-critic:paper")
    config = TrainConfig(agent="actor-critic:paper")
    fresh = make_agent("actor-critic", config.agent_config, 4, specs.DiscreteArray(2))
    assert float(fresh.actor_trunk[0].weight.abs().max()) <= limit and torch.all(fresh.actor_trunk[0].bias == 0)
    assert isinstance(fresh.optimizer, KerasAdam) and fresh.optimizer.defaults["eps"] == 1e-7
    assert fresh.optimizer.defaults["lr"] == 0.01 and fresh.optimizer.defaults["betas"] == (0.9, 0.999)


# ---------------------------------------------------------------------------------------------------------------------
# linear-reinforce:as-written against a plain transcription of the seed's mc_policy_gradient
# ---------------------------------------------------------------------------------------------------------------------

def seed_listing_trajectory(env, theta, lr, episodes, episode_seeds):
    """The seed's listing, line by line (Gymnasium's reset/step in place of gym's), θ after each episode."""
    trajectory = []
    for episode_index in range(episodes):
        episode = []
        start_observation, _ = env.reset(seed=episode_seeds[episode_index])
        t = 0
        while True:
            policy = np.dot(theta, start_observation)
            pi = 1 / (1 + np.exp(-policy))
            if pi >= 0.5:
                action = 1
            else:
                action = 0
            next_observation, reward, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
            episode.append([next_observation, action, pi, reward])
            start_observation = next_observation
            t += 1
            if done:
                break
        for timestep in episode:
            observation, action, pi, reward = timestep
            theta += lr * (1 - pi) * np.transpose(-observation) * reward
        trajectory.append(theta.copy())
    return trajectory


def test_linear_as_written_reproduces_the_seed_listings_parameter_trajectory_to_1e_12(tmp_path, monkeypatch):
    import gymnasium

    from pgmj.agents.linear import LinearReinforce
    from pgmj.training.adapters import episode_seed
    from pgmj.training.loop import train

    recorded, starts = [], []
    original_init, original_update = LinearReinforce.__init__, LinearReinforce.update

    def init(self, *args, **kwargs):
        original_init(self, *args, **kwargs)
        starts.append(self.theta.detach().numpy().copy())

    def update(self, batch):
        result = original_update(self, batch)
        recorded.append(self.theta.detach().numpy().copy())
        return result

    monkeypatch.setattr(LinearReinforce, "__init__", init)
    monkeypatch.setattr(LinearReinforce, "update", update)
    train(TrainConfig(task="gym:CartPole-v1", agent="linear-reinforce:as-written", seed=4, episodes=5),
          tmp_path / "run", progress=False)
    # the first agent made is the trained one (the greedy evaluation after training loads a second one)
    assert starts and np.all((0 <= starts[0]) & (starts[0] < 1))  # θ ~ U[0, 1)⁴
    seeds = [episode_seed(4, i) % 2**31 for i in range(5)]
    expected = seed_listing_trajectory(gymnasium.make("CartPole-v1"), starts[0].copy(), 0.02, 5, seeds)
    assert len(recorded) == 5
    for ours, theirs in zip(recorded, expected):
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-12)
    assert not np.allclose(recorded[0], starts[0])  # it moved
