"""Every Config field of every agent either changes the update or is refused (issue 23).

For each agent, preset and field: the field flipped (a bool negated, another choice, an int + 1 (halved past 1000), a
rate tripled, a coefficient switched between 0 and 0.1, a discount halved) is either refused by
`pgmj.agents.hyper.resolve` (unused under the preset, or an incoherent combination) or gives other
weights after three short episodes of training than the preset's own: no field is silently ignored.
"""

import dataclasses

import pytest
import torch

from pgmj.agents import AGENTS
from pgmj.agents.hyper import resolve
from pgmj.training.config import TrainConfig
from pgmj.training.loop import train

TASK, EPISODES = "gym:CartPole-v1", 3  # short episodes (random policies fall in ~20 steps)
CASES = [(agent.name, preset, field.name) for agent in AGENTS.values() for preset in agent.PRESETS
         for field in dataclasses.fields(agent.Config)]


def flipped(field: dataclasses.Field, value):
    choices, bounds = field.metadata["choices"], field.metadata["bounds"]
    if field.type is bool:
        return not value
    if choices is not None:
        return next(choice for choice in choices if choice != value)
    if field.type is int:  # a step count in the millions moves the learning rate by less than float32 sees at + 1
        return value + 1 if value < 1000 else value // 2
    if bounds == "unit":
        return value * 0.5
    if bounds == "non-negative":
        return 0.0 if value else 0.1
    return value * 3


_weights = {}


# Fields that only a Gaussian head reads, checked on a continuous task
FIELD_TASKS = {"initial_std": "gym:pgmj/CartPoleContinuous-v1"}


def episodes_for(agent, preset) -> int:
    """`EPISODES`, or, for a PPO preset that learns once it holds a rollout, enough for one (every episode of
    a random policy is at least 8 steps)."""
    rollout = getattr(AGENTS[agent].PRESETS[preset], "rollout_steps", 0)
    return EPISODES + rollout // 8


def weights(tmp_path, agent, preset, overrides, task=TASK) -> dict:
    key = (agent, preset, tuple(sorted(overrides.items())), task)
    if key not in _weights:
        config = TrainConfig(task=task, agent=agent, preset=preset, seed=0, episodes=episodes_for(agent, preset),
                             criterion="none", hyper_parameters=overrides)
        folder = tmp_path / f"{agent}-{preset}-{len(_weights)}"
        train(config, folder, progress=False)
        _weights[key] = torch.load(folder / "policy.pt", weights_only=True)["agent"]
    return _weights[key]


def same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(a[k].shape == b[k].shape and torch.equal(a[k], b[k]) for k in a)


@pytest.mark.slow  # 97 cases, 65 s on 2 cores
@pytest.mark.parametrize("agent,preset,name", CASES)
def test_every_config_field_changes_the_trajectory_or_is_refused(tmp_path_factory, agent, preset, name):
    agent_class = AGENTS[agent]
    field = next(f for f in dataclasses.fields(agent_class.Config) if f.name == name)
    value = flipped(field, getattr(agent_class.PRESETS[preset], name))
    try:
        resolve(agent_class, preset, {name: value})
    except ValueError as error:
        print(f"{agent}:{preset} --{name} {value}: refused ({error})")
        return
    root = tmp_path_factory.getbasetemp() / "fields"
    root.mkdir(exist_ok=True)
    task = FIELD_TASKS.get(name, TASK)
    base, changed = weights(root, agent, preset, {}, task), weights(root, agent, preset, {name: value}, task)
    assert not same(base, changed), f"{agent}:{preset} --{name} {value} changed nothing"
