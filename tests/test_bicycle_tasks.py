"""The bicycle domain: the reference equations behind the MuJoCo car's own lane and race tasks."""

import math

import gymnasium
import numpy as np
import pytest

import pgmj  # noqa: F401  (registers the ids)
from pgmj.drivers.centreline import CentrelinePurePursuit as PurePursuit
from pgmj.tasks import bicycle, load
from pgmj.tasks.base import PhysicsBlowupWarning


@pytest.mark.parametrize("task", ["lane", "lane_continuous", "race"])
def test_same_specs_as_the_mujoco_car(task):
    ours, theirs = load("bicycle", task, task_kwargs={"model": "ks"}), load("f1tenth", task)
    assert ours.observation_spec() == theirs.observation_spec() and ours.action_spec() == theirs.action_spec()
    assert ours.control_timestep() == theirs.control_timestep() == 0.02
    assert type(ours.task) is type(theirs.task)  # one task class, two physics


def test_unknown_model_names_the_valid_ones():
    with pytest.raises(ValueError, match="model must be one of ks, st"):
        load("bicycle", "lane", task_kwargs={"model": "mb"})


@pytest.mark.parametrize("model", sorted(bicycle.MODELS))
def test_a_placed_car_rolls_without_slip_on_every_model(model):
    physics = bicycle.BicyclePhysics(model).env(0)
    physics.place(1.0, 2.0, 0.3, 2.0, 0.2)
    x, y, theta, vx, vy, yaw_rate = physics.planar_state()
    assert (x, y, theta) == pytest.approx((1.0, 2.0, 0.3))
    assert (vx, vy) == pytest.approx((2.0 * math.cos(0.3), 2.0 * math.sin(0.3)))  # the rear axle: no sideslip
    assert yaw_rate == pytest.approx(2.0 * math.tan(0.2) / bicycle.CAR.wheelbase)
    assert physics.speed() == pytest.approx(2.0) and physics.steer_angle() == pytest.approx(0.2)


def test_the_kinematic_lane_follows_the_rigid_mujoco_car():
    """The same open-loop steering, 1 s at 2 m/s: the lane states of KS and the rigid-tyre MuJoCo car agree."""
    steer = [0.0] * 10 + [0.15] * 25 + [-0.1] * 15
    states = {}
    for name, env in (("ks", load("bicycle", "lane_continuous", task_kwargs={"model": "ks", "random": 0})),
                      ("mujoco", load("f1tenth", "lane_continuous", task_kwargs={"tyre": "rigid", "random": 0}))):
        env.reset()
        states[name] = np.array([env.step(np.array([phi])).observation["state"] for phi in steer])
    error = np.abs(states["ks"] - states["mujoco"]).max(axis=0)
    print(f"max |KS − MuJoCo rigid| over 1 s: e_y {error[0]:.4f} m, ė_y {error[1]:.4f} m/s, e_ψ {error[2]:.4f} rad,"
          f" ė_ψ {error[3]:.4f} rad/s")
    assert error[0] < 0.01 and error[2] < 0.02


def test_the_sign_rule_keeps_the_lane_on_both_models():
    for model in bicycle.MODELS:
        env = load("bicycle", "lane", task_kwargs={"model": model, "random": 0})
        timestep, steps = env.reset(), 0
        while not timestep.last():
            e_psi, e_psi_dot = timestep.observation["state"][2:]
            timestep = env.step(int(e_psi + 0.1 * e_psi_dot > 0))
            steps += 1
        assert steps == 500 and timestep.discount == 1.0, model


def test_pure_pursuit_laps_the_kinematic_race_and_the_state_blowup_ends_with_discount_0():
    env = load("bicycle", "race", task_kwargs={"model": "ks", "laps": 1, "track": "cedar", "random": 0})
    policy = PurePursuit(lookahead=2.0, c=0.5)
    timestep = env.reset()
    while not timestep.last():
        timestep = env.step(policy.act(timestep.observation))
    assert timestep.discount == 0.0 and env.task.step_info()["laps"] == 1 and env.task.step_info()["is_success"]
    env.reset()
    env.physics.place(0.0, 0.0, math.nan, 1.0, 0.0)
    with pytest.warns(PhysicsBlowupWarning, match="equations"):  # the MuJoCo car's rule: it warns
        timestep = env.step(np.array([0.0, 0.0]))
    assert timestep.last() and timestep.discount == 0.0 and timestep.reward == 0.0


@pytest.mark.parametrize("gym_id", ["pgmj/BicycleLane-v0", "pgmj/BicycleRace-v0"])
def test_gymnasium_ids(gym_id):
    env = gymnasium.make(gym_id)
    observation, _ = env.reset(seed=0)
    again, _ = env.reset(seed=0)
    np.testing.assert_equal(observation, again)
    observation, reward, terminated, truncated, _ = env.step(env.action_space.sample())
    assert np.isfinite(observation).all() and not terminated
    env.close()
