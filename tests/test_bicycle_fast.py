"""The bicycle worlds' fast stepping held to the trajectories the numpy RK4 wrote before it (dbefdf9).

``tests/fixtures/bicycle_rollouts_dbefdf9.npz`` holds, for bicycle/lane and bicycle/race on each model, a seeded
random-action rollout through the public dm_env step (episodes restarted as they end): every observation,
reward, discount and the physics' planar state. Recorded once, at dbefdf9, by `record` below:

    PYTHONPATH=. python -c "import tests.test_bicycle_fast as t; t.record()"
"""

from pathlib import Path

import numpy as np
import pytest

from pgmj.tasks import load

FIXTURE = Path(__file__).parent / "fixtures" / "bicycle_rollouts_dbefdf9.npz"
STEPS = 1500
CASES = [(task, model) for task in ("lane", "race") for model in ("ks", "st")]
# Where the arithmetic is today's operation for operation, the trajectories are equal bit for bit; a bound, and
# the measured error printed, only for what `ORDER_CHANGED` lists (none today).
ORDER_CHANGED = {}


def actions(task, steps=STEPS, seed=0):
    """The rollout's actions: the lane's indices at random; on the race (a, φ) with a ~ U(−2, 6) m/s² (mostly
    throttle, so that the car passes the ST model's 0.5 m/s kinematic switch and goes on at speed) and φ ~ U(±φ_max)."""
    rng = np.random.default_rng(seed)
    if task == "lane":
        return rng.integers(0, 2, size=steps)
    return np.stack([rng.uniform(-2.0, 6.0, steps), rng.uniform(-0.4189, 0.4189, steps)], axis=1)


def rollout(task, model, steps=STEPS) -> dict:
    env = load("bicycle", task, task_kwargs={"model": model, "random": 0})
    out = {name: [] for name in ("observation", "reward", "discount", "planar", "steer")}
    timestep = env.reset()
    for action in actions(task, steps):
        if timestep.last():
            timestep = env.reset()
        timestep = env.step(action)
        out["observation"].append(timestep.observation["state"])
        out["reward"].append(timestep.reward)
        out["discount"].append(timestep.discount)
        out["planar"].append(env.physics.planar_state())
        out["steer"].append(env.physics.steer_angle())
    return {name: np.asarray(values, dtype=float) for name, values in out.items()}


def record(path=FIXTURE):
    arrays = {f"{task}-{model}-{name}": values for task, model in CASES
              for name, values in rollout(task, model).items()}
    np.savez_compressed(path, **arrays)


@pytest.mark.parametrize("task, model", CASES)
def test_the_fast_bicycle_steps_the_recorded_trajectory(task, model):
    recorded = np.load(FIXTURE)
    now = rollout(task, model)
    for name, values in now.items():
        before = recorded[f"{task}-{model}-{name}"]
        error = float(np.max(np.abs(values - before)))
        print(f"bicycle/{task} {model} {name}: max |now − dbefdf9| = {error:.3g}")
        if (task, model) in ORDER_CHANGED:
            assert error <= ORDER_CHANGED[(task, model)], name
        else:
            assert np.array_equal(values, before), name


def test_the_rollouts_cover_both_branches_and_the_ends():
    """The fixture is worth holding to: the race's ST run crosses the kinematic switch, and episodes end."""
    recorded = np.load(FIXTURE)
    speed = recorded["race-st-observation"][:, 4]
    assert speed.min() < 0.5 < speed.max()
    for task, model in CASES:
        assert (recorded[f"{task}-{model}-discount"] == 0).sum() >= 2, (task, model)


def test_the_float_rk4_is_the_batch_rk4_bit_for_bit():
    """`rk4_floats` of the tuple rates against `rk4_step` of the batch derivatives, on random states of both ST
    branches (|v| either side of the 0.5 m/s switch) and random inputs."""
    from pgmj.reference import bicycle as equations

    rng = np.random.default_rng(3)
    for _ in range(300):
        st = rng.uniform(-1, 1, 7) * (5, 5, 0.42, 6, 3.2, 4, 0.3)
        ks = rng.uniform(-1, 1, 4) * (5, 5, 3.2, 6)
        rate, accel, steer = rng.uniform(-3.2, 3.2), rng.uniform(-9.5, 9.5), rng.uniform(-0.42, 0.42)
        batch = equations.rk4_step(equations.single_track_derivative, st, 0.0025, rate, accel)
        floats = equations.rk4_floats(equations.single_track_rates, tuple(st.tolist()), 0.0025, rate, accel)
        assert np.array_equal(batch, floats)
        batch = equations.rk4_step(equations.kinematic_derivative, ks, 0.0025, accel, steer)
        floats = equations.rk4_floats(equations.kinematic_rates, tuple(ks.tolist()), 0.0025, accel, steer)
        assert np.array_equal(batch, floats)
