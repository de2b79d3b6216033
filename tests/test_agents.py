"""The agents' maths: score functions against their analytic forms, returns, GAE, policy heads."""

import numpy as np
import pytest
import torch
from dm_env import specs
from hypothesis import given, settings
from hypothesis import strategies as st
from torch.distributions import Categorical, Normal

from pgmj.agents import AGENTS, agent_class, make_agent
from pgmj.agents.linear import LinearReinforce, linear_sigmoid_score
from pgmj.agents.policies import (Batch, CategoricalHead, GaussianHead, make_head, observation_vector,
                                  spec_from_dict, spec_to_dict)
from pgmj.agents.returns import discounted_cumsum, discounted_returns, gae_advantages, normalised_returns
from pgmj.training.config import TrainConfig


def agent_config(name):
    return TrainConfig(agent=name).agent_config

finite = st.floats(-3, 3, allow_nan=False)


@settings(max_examples=40, deadline=None)
@given(theta=st.lists(finite, min_size=4, max_size=4), state=st.lists(finite, min_size=4, max_size=4),
       action=st.sampled_from([0.0, 1.0]))
def test_linear_sigmoid_autograd_score_equals_a_minus_pi_times_s(theta, state, action):
    agent = LinearReinforce(agent_config("linear-reinforce"), 4, specs.DiscreteArray(2))
    with torch.no_grad():
        agent.theta.copy_(torch.tensor(theta))
    s = torch.tensor(state)
    agent.distribution(s).log_prob(torch.tensor(action)).backward()
    expected = linear_sigmoid_score(torch.tensor(theta), s, action)
    torch.testing.assert_close(agent.theta.grad, expected, atol=1e-5, rtol=1e-4)


@settings(max_examples=40, deadline=None)
@given(state=st.lists(finite, min_size=3, max_size=3), action=st.integers(0, 2), seed=st.integers(0, 1000))
def test_softmax_linear_score_equals_phi_minus_its_expectation(state, action, seed):
    # Logits θ_bᵀs, i.e. φ(s, a) = e_a ⊗ s: ∇_θ log π(a|s) = φ(s, a) − Σ_b π(b|s) φ(s, b).
    torch.manual_seed(seed)
    head = CategoricalHead(3, specs.DiscreteArray(3))
    s = torch.tensor(state)
    distribution = head(s)
    distribution.log_prob(torch.tensor(action)).backward()
    pi = distribution.probs.detach()
    phi = torch.zeros(3, 3)
    phi[action] = s
    expected = phi - pi[:, None] * s[None, :]
    torch.testing.assert_close(head.logits.weight.grad, expected, atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(head.logits.bias.grad, torch.eye(3)[action] - pi, atol=1e-5, rtol=1e-4)


def test_discounted_returns_on_hand_computed_cases():
    torch.testing.assert_close(discounted_returns([1, 1, 1], 0.5), torch.tensor([1.75, 1.5, 1.0]))
    torch.testing.assert_close(discounted_returns([0, 0, 2], 0.9), torch.tensor([1.62, 1.8, 2.0]))
    torch.testing.assert_close(discounted_returns([1, 1], 0.5, bootstrap=4.0), torch.tensor([2.5, 3.0]))
    torch.testing.assert_close(discounted_returns([1, 2, 3], 1.0), torch.tensor([6.0, 5.0, 3.0]))
    torch.testing.assert_close(discounted_returns([1, 2, 3], 0.0), torch.tensor([1.0, 2.0, 3.0]))


def test_gae_with_lambda_one_is_the_return_minus_the_value_and_with_zero_the_td_error():
    rewards, values = torch.tensor([1.0, 0.5, 2.0]), torch.tensor([0.3, -0.2, 0.7])
    gamma, bootstrap = 0.9, 1.5
    mc = discounted_returns(rewards, gamma, bootstrap=bootstrap)
    torch.testing.assert_close(gae_advantages(rewards, values, bootstrap, gamma, 1.0), mc - values)
    next_values = torch.tensor([-0.2, 0.7, bootstrap])
    torch.testing.assert_close(gae_advantages(rewards, values, bootstrap, gamma, 0.0),
                               rewards + gamma * next_values - values)


def test_head_is_categorical_for_discrete_and_gaussian_for_bounded_specs():
    assert isinstance(make_head(8, specs.DiscreteArray(2))(torch.zeros(8)), Categorical)
    gaussian = make_head(8, specs.BoundedArray((1,), np.float64, -10, 10))
    assert isinstance(gaussian, GaussianHead) and isinstance(gaussian(torch.zeros(8)), Normal)
    assert any(name == "log_std" for name, _ in gaussian.named_parameters())


def test_gaussian_actions_respect_the_bounds_and_greedy_is_the_mean():
    spec = specs.BoundedArray((1,), np.float64, -0.4189, 0.4189)
    head = GaussianHead(4, spec, initial_std=5.0)
    torch.manual_seed(0)
    for _ in range(200):
        action = head.to_env_action(head(torch.randn(4)).sample())
        assert action.dtype == np.float64 and action.shape == (1,)
        assert spec.minimum <= action[0] <= spec.maximum
    with torch.no_grad():
        head.mean.weight.zero_()
        head.mean.bias.fill_(0.5)
    np.testing.assert_allclose(head.to_env_action(head.greedy(head(torch.zeros(4)))), [0.5 * 0.4189])


def test_gaussian_log_prob_gradient_reaches_log_std():
    head = GaussianHead(2, specs.BoundedArray((1,), np.float64, -10, 10))
    distribution = head(torch.ones(2))
    head.log_prob(distribution, torch.tensor([0.3])).backward()
    assert head.log_std.grad is not None and torch.all(head.log_std.grad != 0)


def test_observation_vector_concatenates_arrays_in_key_order():
    observation = {"pose": np.array([1.0, 2.0, 3.0]), "speed": np.float64(4.0), "steer": np.array([[5.0]])}
    np.testing.assert_array_equal(observation_vector(observation), np.arange(1, 6, dtype=np.float32))


def test_action_spec_round_trips_through_its_description():
    for spec in (specs.DiscreteArray(3), specs.BoundedArray((1,), np.float64, -10, 10)):
        again = spec_from_dict(spec_to_dict(spec))
        assert type(again) is type(spec) and again.shape == spec.shape


def test_registry_names_and_unknown_agent():
    assert set(AGENTS) == {"reinforce", "actor-critic", "ppo", "linear-reinforce"}
    with pytest.raises(ValueError, match="unknown agent"):
        agent_class("dqn")


def test_linear_reinforce_rejects_a_continuous_task():
    with pytest.raises(ValueError, match="two discrete actions"):
        LinearReinforce(agent_config("linear-reinforce"), 4, specs.BoundedArray((1,), np.float64, -1, 1))


ALL_PRESETS = [f"{name}:{preset}" for name, agent in AGENTS.items() for preset in agent.PRESETS]


@pytest.mark.parametrize("name", ALL_PRESETS)
def test_one_update_on_a_fake_episode_changes_the_policy_and_reports_finite_losses(name):
    torch.manual_seed(0)
    config = TrainConfig(agent=name)
    model = make_agent(config.agent, config.agent_config, 4, specs.DiscreteArray(2))
    steps = max(30, getattr(config.agent_config, "rollout_steps", 0))  # a PPO rollout is learnt from once whole
    observations = np.random.default_rng(0).normal(size=(steps, 4)).astype(np.float32)
    actions = [model.act(o)[1] for o in observations]
    before = [p.detach().clone() for p in model.parameters()]
    losses = model.update(Batch(observations, actions, np.ones(steps), observations[-1], 0.0, True))
    assert set(losses) == set(model.LOSS_NAMES) and all(np.isfinite(v) for v in losses.values())
    assert any(not torch.equal(b, p) for b, p in zip(before, model.parameters()))


def test_presets_are_what_their_names_say():
    paper, a2c, ppo = (TrainConfig(agent=n).agent_config for n in ("actor-critic:paper", "actor-critic", "ppo"))
    # the Keras listing: shared Dense(128, relu), glorot, Keras's Adam lr 0.01 ε 1e-7, Huber, summed, per episode
    assert (paper.hidden, paper.activation, paper.shared_trunk, paper.init, paper.optimizer, paper.lr,
            paper.adam_eps, paper.gamma, paper.advantage, paper.normalise_returns, paper.value_in_actor_loss,
            paper.critic_loss, paper.loss_reduction, paper.value_coef, paper.entropy_coef, paper.max_grad_norm) == \
        (128, "relu", True, "keras", "keras", 0.01, 1e-7, 0.99, "mc", True, True, "huber", "sum", 1.0, 0.0, 0.0)
    assert TrainConfig(agent="actor-critic").preset == "tuned" and a2c.advantage == "gae" and a2c.update_every > 0
    assert not hasattr(a2c, "epochs") and not hasattr(a2c, "clip_ratio")  # A2C: one step a segment, no clip
    assert ppo.epochs == 4 and ppo.clip_ratio == 0.2
    written = TrainConfig(agent="linear-reinforce:as-written").agent_config
    assert (written.rule, written.lr) == ("as-written", 0.02)
    assert TrainConfig(agent="linear-reinforce").preset == "right"
    model = make_agent("actor-critic", paper, 4, specs.DiscreteArray(2))
    assert model.update_every == 0 and model.critic_trunk is model.actor_trunk


def test_linear_as_written_acts_deterministically_and_starts_from_uniform_weights():
    torch.manual_seed(0)
    model = make_agent("linear-reinforce", agent_config("linear-reinforce:as-written"), 4, specs.DiscreteArray(2))
    theta = model.theta.detach().numpy()
    assert theta.dtype == np.float64 and np.all((0 <= theta) & (theta < 1)) and model.optimizer is None
    state = np.array([0.1, -0.2, 0.05, 0.3], dtype=np.float32)
    assert len({model.act(state)[0] for _ in range(20)}) == 1
    assert model.act(state)[0] == int(1 / (1 + np.exp(-theta @ state.astype(np.float64))) >= 0.5)


def test_keras_normalised_returns_use_the_population_std_plus_float32_eps():
    returns = discounted_cumsum([1.0, 1.0, 1.0, 1.0], 0.99)
    expected = (returns - returns.mean()) / (returns.std() + np.finfo(np.float32).eps)
    np.testing.assert_allclose(normalised_returns(torch.tensor([1.0, 1, 1, 1], dtype=torch.float64), 0.99).numpy(),
                               expected, rtol=0, atol=1e-15)
    assert float(normalised_returns(torch.tensor([1.0]), 0.99)) == 0.0


def test_ppo_log_ratio_is_clamped_so_an_overflowing_ratio_leaves_the_loss_and_gradients_finite():
    # log ρ = 100 overflows float32's exp (88.7): unclamped, ρ·A is −inf and the step writes NaN weights
    # (as `cartpole/balance_continuous` seed 2 did at episode 701 of the full study)
    from pgmj.agents.ppo import LOG_RATIO_MAX
    torch.manual_seed(0)
    config = TrainConfig(agent="ppo")
    model = make_agent(config.agent, config.agent_config, 4, specs.BoundedArray((1,), np.float64, -1, 1))
    observations = np.random.default_rng(0).normal(size=(8, 4)).astype(np.float32)
    actions = [model.act(o)[1] for o in observations]
    batch = Batch(observations, actions, np.ones(8), observations[-1], 1.0, False)
    log_probs = model.head.log_prob(model.distribution(batch.observations), batch.actions).detach()
    loss, terms = model.loss(batch, -torch.ones(8), torch.zeros(8), log_probs - 100.0)
    loss.backward()
    assert torch.isfinite(loss) and all(np.isfinite(v) for v in terms.values())
    assert all(bool(torch.isfinite(p.grad).all()) for p in model.parameters() if p.grad is not None)
    assert terms["policy_loss"] == pytest.approx(np.exp(LOG_RATIO_MAX), rel=1e-5)  # −mean(ρ_max · −1)


def test_the_numpy_discounted_cumsum_gives_scipy_lfilters_bits():
    """y_t = x_t + c·y_{t+1} in float64 is scipy.signal.lfilter([1], [1, −c]) on the reversed x, bit for bit
    (with and without an initial state), row by row over a batch."""
    scipy_signal = pytest.importorskip("scipy.signal")
    rng = np.random.default_rng(0)
    for c in (0.99, 0.99 * 0.95, 0.5, 1.0, 0.0):
        for n in (1, 2, 17, 500):
            x, initial = rng.normal(size=(3, n)) * 10, rng.normal()
            for row in x:
                theirs, _ = scipy_signal.lfilter([1.0], [1.0, -c], row[::-1], zi=[c * initial])
                assert np.array_equal(discounted_cumsum(row, c, initial), theirs[::-1])
            theirs = scipy_signal.lfilter([1.0], [1.0, -c], x[:, ::-1], axis=1)[:, ::-1]
            assert np.array_equal(discounted_cumsum(x, c), theirs)

