"""The cross matrix (`pgmj.study.cross`): its declared plan, its worlds, and a tiny run end to end."""

import dataclasses
import json

import numpy as np
import pytest

from pgmj.study import cross
from pgmj.study.plan import FULL, QUICK, CrossBudget
from pgmj.tasks import load
from pgmj.training.adapters import DmEnvironment, make_environment


def test_every_setting_is_a_full_block_of_worlds():
    """Each setting trains on every model and evaluates on every model: 3 × 3 cells, declared before a run."""
    assert cross.MODELS == ("mujoco", "ks", "stl")  # ST: the saturating single track (issue 22)
    for road, speed in cross.SETTINGS:
        names = [w.name for w in cross.worlds(road, speed)]
        assert len(set(names)) == len(cross.MODELS)
    planned = cross.plan(FULL.cross)
    assert len(planned) == len(cross.SETTINGS) * len(cross.MODELS) * len(cross.AGENTS) * FULL.cross.seeds
    assert FULL.cross.seeds == 10 and set(FULL.cross.episodes) == {cross.setting_key(*s) for s in cross.SETTINGS}


def test_the_quick_budget_keeps_the_matrix_small():
    assert len(cross.plan(QUICK.cross)) <= 12


@pytest.mark.parametrize("world", cross.every_world(), ids=lambda w: w.name)
def test_each_world_is_its_task_with_its_kwargs(world):
    """The run's task_kwargs build the world: its model, its speed; the episodes' seeds reach its starts."""
    config = cross.train_config(world, "ppo", 3, 10)
    env = make_environment(config, config.seed)
    expected = DmEnvironment(load(*world.task.split("/"), task_kwargs={**world.task_kwargs, "random": 0}))
    assert env.env.task.speed == world.speed
    assert type(env.env.physics).__module__ == f"pgmj.tasks.{cross.MODEL_TASK[world.model]}"
    if world.model != "mujoco":
        assert env.env.physics.model == world.model
    for seed in (5, 6):
        assert np.array_equal(env.reset(seed), expected.reset(seed))
    assert (config.task_kwargs == {}) == (world.model == "mujoco" and world.speed == cross.LANE_DEFAULT_SPEED)


def test_cells_count_kept_seeds_with_wilson_intervals():
    c = cross.cell([500.0, 480.0, 100.0, 475.0])
    assert (c["kept"], c["n"], c["median"]) == (3, 4, 477.5)
    low, high = c["wilson"]
    assert 0.3 < low < 0.75 < high < 1.0


@pytest.mark.slow
def test_a_tiny_matrix_end_to_end(tmp_path):
    """Two seeds, three episodes a run, on the lane at 2 m/s: every (agent, trained, evaluated) cell is in the table,
    and a policy's greedy return on its own world, evaluated again, is the one its run wrote."""
    budget = dataclasses.replace(QUICK, cross=CrossBudget(seeds=2, episodes={"lane@2": 3}, evaluation_episodes=20))
    part = cross.section(tmp_path, budget, workers=1)
    json.dumps(part)  # the study caches it as JSON
    assert not part["failures"]
    cells = {(c["agent"], c["trained"], c["evaluated"]): c for c in part["cells"]}
    names = [w.name for w in cross.worlds("lane", 2.0)]
    assert set(cells) == {(a, t, e) for a in cross.AGENTS for t in names for e in names}
    assert all(c["n"] == 2 for c in cells.values())
    lines = cross.findings(part)
    table = [line for line in lines if line.startswith("| ") and "trained on" not in line]
    assert len(table) == len(cross.AGENTS) * len(names) and all(line.count("|") == 2 + len(names) + 1 for line in table)
    world = cross.worlds("lane", 2.0)[1]  # KS: its own world built from its task_kwargs
    run = cross.folder(tmp_path, world, "ppo", 1)
    written = json.loads((run / "summary.json").read_text())["evaluation"]
    again = cross.greedy_on_worlds(str(run), [dataclasses.asdict(world)], len(written["returns"]))
    print(f"own world, written {written['mean']!r}, evaluated again {again[world.name]!r}")
    assert again[world.name] == written["mean"]
    assert cells[("ppo", world.name, world.name)]["returns"][1] == written["mean"]


def test_the_verdict_names_the_training_world_whose_policies_lose_most_elsewhere():
    def c(agent, trained, evaluated, kept):
        return {"setting": "lane@4", "agent": agent, "trained": trained, "evaluated": evaluated, "kept": kept, "n": 10}

    names = [w.name for w in cross.worlds("lane", 4.0)]  # MuJoCo, KS, ST
    kept = {(names[1], names[1]): 10, (names[1], names[0]): 2, (names[1], names[2]): 2}
    cells = [c("ppo", t, e, kept.get((t, e), 9)) for t in names for e in names]
    text = cross.verdict({"cells": cells})
    print(text)
    assert "ppo at 4 m/s keeps the lane in 28/30 evaluations on its own world and 40/60 on the others" in text
    assert "(trained on KS: 10/10 on it, 4/20 elsewhere)" in text and cross.verdict({}) == ""
