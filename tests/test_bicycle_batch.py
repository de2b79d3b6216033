"""The bicycle worlds' one form: each model's equations (`pgmj.reference`) stepped over arrays of N envs, the single
env being N = 1. Held to the physics (the kinematic circle, the single track's `simulate_single_track`) at a
tolerance, and to itself: an env in a batch steps as that env alone, bit for bit (one code path)."""

import math

import numpy as np
import pytest

from pgmj.reference import bicycle as equations
from pgmj.tasks import bicycle, load
from pgmj.tasks.vector import BicycleEngine, EnvBatch

CAR = bicycle.CAR


def actions(task, steps, seed):
    rng = np.random.default_rng(seed)
    if task == "lane":
        return rng.integers(0, 2, size=steps)
    return np.stack([rng.uniform(-2.0, 6.0, steps), rng.uniform(-CAR.steer_max, CAR.steer_max, steps)], axis=1)


@pytest.mark.parametrize("task", ["lane", "race"])
@pytest.mark.parametrize("model", sorted(bicycle.MODELS))
def test_an_env_in_a_batch_of_4_steps_as_that_env_alone_bit_for_bit(task, model):
    """4 envs from 4 seeds, random actions (each env its own), 120 steps, episodes restarted as they end: each env's
    observations, rewards and ends are those of the single env (`pgmj.tasks.bicycle.BicycleEnvironment`)."""
    steps, n = 120, 4
    batch = EnvBatch("bicycle", task, n, max_episode_steps=500, model=model)
    assert isinstance(batch.engine, BicycleEngine)
    moves = [actions(task, steps, seed) for seed in range(n)]
    records = {i: [] for i in range(n)}
    for i in range(n):
        batch.reset_env(i, 10 + i)
    for t in range(steps):
        observations, rewards, terminated, truncated = batch.step(np.arange(n), np.stack([m[t] for m in moves]))
        for i in range(n):
            records[i].append((observations[i].tolist(), float(rewards[i]), bool(terminated[i]), bool(truncated[i])))
            if terminated[i] or truncated[i]:
                batch.reset_env(i)
    ends = 0
    for i in range(n):
        env = load("bicycle", task, task_kwargs={"model": model, "time_limit": math.inf})
        env.task.random.seed(10 + i)
        env.reset()
        alone, count = [], 0
        for t in range(steps):
            reward, discount, observation = env.transition(moves[i][t])
            count += 1
            end = discount is not None or count >= 500
            alone.append((observation["state"].tolist(), float(reward), discount == 0.0, count >= 500 or discount == 1.0))
            if end:
                env.reset()
                count = 0
                ends += 1
        assert alone == records[i]
    assert ends >= 1 or task == "race"  # the lane's random steering leaves the lane: resets were compared


def test_the_kinematic_world_drives_the_kinematic_circle():
    """KS at constant speed and steering (the servo settled): the rear axle stays on the circle of radius L/tan φ
    about its centre, to 1e-9 m over 2 s (RK4 at 2.5 ms)."""
    physics = bicycle.BicyclePhysics("ks").env(0)
    phi, speed = 0.3, 2.0
    physics.place(0.0, 0.0, 0.0, speed, phi)
    radius = CAR.wheelbase / math.tan(phi)
    worst = 0.0
    for _ in range(100):
        physics.command(phi, 0.0, speed)
        physics.step(8)
        x, y, *_ = physics.planar_state()
        worst = max(worst, abs(math.hypot(x, y - radius) - radius))
    print(f"max |distance from the centre − L/tan φ| {worst:.2g} m")
    assert worst < 1e-9


def test_the_single_track_world_steps_simulate_single_track():
    """The same inputs through the ``st`` world and `pgmj.reference.bicycle.simulate_single_track` at the world's
    substep (the servo's rate rule is the same): 2 s from 1 m/s, throttle and a steering sweep. Agreement to
    1e-9 (m, rad, m/s, rad/s), printed."""
    physics = bicycle.BicyclePhysics("st").env(0)
    steps, substeps = 100, 8
    t = np.arange(steps) * 0.02
    steer, accel = 0.35 * np.sin(3.0 * t), np.where(t < 1.0, 2.0, -1.0)
    physics.place(0.0, 0.0, 0.0, 1.0, 0.0)
    start = bicycle.SingleTrack.place(0.0, 0.0, 0.0, 1.0, 0.0)
    world = []
    for k in range(steps):
        physics.command(steer[k], accel[k], 0.0)
        physics.step(substeps)
        world.append(physics.planar_state())
    run = equations.simulate_single_track(start, np.repeat(accel, substeps), np.repeat(steer, substeps),
                                          CAR.timestep)[substeps::substeps]
    reference = np.array(bicycle.SingleTrack.planar(run.T, None)).T
    error = np.abs(np.array(world) - reference).max()
    print(f"max |world − simulate_single_track| {error:.2g}")
    assert error < 1e-9
