"""The f1tenth domain: specs, observations, the lane analogy's signs, bad actions, Gymnasium ids."""

import math
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import pgmj  # noqa: F401  (registers the Gymnasium ids)
from pgmj.tasks import base as pgmj_base
from pgmj.tasks import f1tenth, load

CAR = f1tenth.CAR


def test_drive_observations_are_the_bicycle_state_at_the_start():
    env = load("f1tenth", "drive", task_kwargs={"initial_pose": (1.0, -2.0, 0.7), "initial_speed": 1.5,
                                                  "initial_steer": 0.2})
    obs = env.reset().observation
    np.testing.assert_allclose(obs["pose"], (1.0, -2.0, 0.7), atol=1e-12)
    assert math.isclose(obs["speed"][0], 1.5, abs_tol=1e-12) and math.isclose(obs["steer"][0], 0.2, abs_tol=1e-12)
    assert all(v.dtype == np.float64 for v in obs.values())
    obs = env.step((0.0, 0.2)).observation
    # the slip hinges' start-up transient: measured +1.07e-3 m/s after 10 ms (+0.98e-3 at the old 1 ms step)
    assert math.isclose(obs["speed"][0], 1.5, abs_tol=2e-3), obs
    assert math.isclose(obs["pose"][2], 0.7 + 1.5 * math.tan(0.2) / CAR.wheelbase * 0.01, abs_tol=1e-4), obs


def test_drive_has_no_termination_and_a_configurable_time_limit():
    env = load("f1tenth", "drive", task_kwargs={"time_limit": 0.5})
    ts = env.reset()
    n = 0
    while not ts.last():
        ts = env.step((1.0, 0.0))
        n += 1
    assert n == 50 and ts.discount == 1.0


@pytest.mark.parametrize("action", [(10.0, 0.0), (0.0, 0.42), (np.nan, 0.0), (0.0, np.inf), (1.0,), "fast"])
def test_drive_rejects_bad_actions_before_touching_the_physics(action):
    env = load("f1tenth", "drive")
    env.reset()
    qpos = env.physics.data.qpos.copy()
    with pytest.raises(ValueError):
        env.step(action)
    np.testing.assert_array_equal(env.physics.data.qpos, qpos)


@pytest.mark.parametrize("task, action", [("lane", 2), ("lane", -1), ("lane", 0.5), ("lane", np.nan),
                                          ("lane_continuous", [0.5]), ("lane_continuous", [np.nan])])
def test_lane_rejects_bad_actions(task, action):
    env = load("f1tenth", task, task_kwargs={"random": 0})
    env.reset()
    with pytest.raises(ValueError):
        env.step(action)


def test_lane_action_0_steers_left_and_raises_e_psi_like_the_pole_angle():
    # cart-pole: action 0 pushes toward −x, which raises θ; here action 0 steers left, raising e_ψ
    assert f1tenth.LANE_STEER_BY_ACTION == (CAR.steer_max, -CAR.steer_max)
    rises = {}
    for action in (0, 1):
        env = load("f1tenth", "lane", task_kwargs={"random": 0, "start_range": 0.0})
        first = env.reset().observation["state"]
        for _ in range(10):
            ts = env.step(action)
        rises[action] = ts.observation["state"][2] - first[2]
    print("e_ψ change after 0.2 s:", rises)
    assert rises[0] > 0.05 and rises[1] < -0.05, rises


@pytest.mark.parametrize("tyre, e_y_tolerance", [("rigid", 0.005), ("slip", 0.008)])
def test_lane_state_is_float64_and_its_rates_match_finite_differences(tyre, e_y_tolerance):
    env = load("f1tenth", "lane_continuous", task_kwargs={"random": 3, "tyre": tyre})
    ts = env.reset()
    states = [ts.observation["state"]]
    for k in range(40):
        ts = env.step([0.15 + 0.1 * math.sin(k / 5)])
        if ts.last():
            break
        states.append(ts.observation["state"])
    assert len(states) > 20
    s = np.array(states)
    assert s.dtype == np.float64 and s.shape[1] == 4
    dt = f1tenth.LANE_CONTROL_TIMESTEP
    fd = (s[2:, [0, 2]] - s[:-2, [0, 2]]) / (2 * dt)
    err = np.abs(fd - s[1:-1, [1, 3]]).max(axis=0)
    print("max |finite difference − rate| for (e_y, e_ψ):", err)
    # central differences over 40 ms miss the yaw-acceleration kicks of each 20 ms steering step:
    # ~0.04 rad/s on rates of ~1 rad/s (at 1 ms the yaw-rate reading matches to < 0.003); the slip
    # tyre's lateral velocity has dynamics of its own (measured 0.0036 m/s against 0.0033 rigid)
    assert err[0] < e_y_tolerance and err[1] < 0.06, err


def test_lane_terminates_with_discount_0_on_leaving_the_lane():
    env = load("f1tenth", "lane", task_kwargs={"random": 0})
    ts = env.reset()
    n = 0
    while not ts.last():
        ts = env.step(0)
        n += 1
    e_y, _, e_psi, _ = ts.observation["state"]
    assert ts.discount == 0.0 and n < 100
    assert abs(e_y) > 0.4 or abs(e_psi) > 0.5, ts.observation


def test_lane_is_solvable_for_500_steps_by_a_bang_bang_state_feedback():
    env = load("f1tenth", "lane", task_kwargs={"random": 1})
    ts, total, worst = env.reset(), 0.0, 0.0
    while not ts.last():
        e_y, e_y_dot, e_psi, e_psi_dot = ts.observation["state"]
        ts = env.step(int(0.5 * e_y + 0.3 * e_y_dot + 1.0 * e_psi + 0.1 * e_psi_dot > 0))
        total += ts.reward
        worst = max(worst, abs(ts.observation["state"][0]))
    print(f"return {total}, worst |e_y| {worst:.3f} m")
    assert total == 500 and ts.discount == 1.0


def test_default_track_turns_both_ways_and_geometry_is_configurable():
    task = f1tenth.Lane(random=0)
    assert task.track.curvature.max() > 0.2 and task.track.curvature.min() < -0.2
    circle = np.stack([np.cos(t := np.linspace(0, 2 * np.pi, 200, endpoint=False)), np.sin(t)], 1) * 3.0
    env = load("f1tenth", "lane", task_kwargs={"centreline": circle, "lane_half_width": 0.3, "speed": 1.0,
                                                "random": 0})
    env.reset()
    assert math.isclose(env.task.track.length, 2 * math.pi * 3.0, rel_tol=1e-3)
    assert math.isclose(env.physics.speed(), 1.0, abs_tol=1e-9)
    with pytest.raises(ValueError):
        f1tenth.Lane(lane_half_width=-1.0)
    with pytest.raises(ValueError):
        f1tenth.Lane(centreline=np.zeros((3, 2)))


def test_a_blow_up_ends_the_episode_with_discount_0_and_a_warning():
    env = load("f1tenth", "drive")
    env.reset()
    env.physics.data.qvel[0] = np.nan
    with pytest.warns(pgmj_base.PhysicsBlowupWarning):
        ts = env.step((0.0, 0.0))
    assert ts.last() and ts.discount == 0.0
    assert all(np.isfinite(v).all() for v in ts.observation.values())


def test_cartpole_mapping_is_documented_identity():
    state = np.array([0.1, -0.2, 0.3, -0.4])
    np.testing.assert_array_equal(f1tenth.cartpole_state_from_lane_state(state), state)


@pytest.mark.parametrize("gym_id", ["pgmj/F1TenthDrive-v0", "pgmj/F1TenthLane-v0", "pgmj/F1TenthLaneContinuous-v0"])
def test_gymnasium_check_env_passes(gym_id):
    env = gymnasium.make(gym_id)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    env.close()


@pytest.mark.parametrize("task", ["drive", "lane", "lane_continuous"])
def test_every_car_task_defaults_to_the_slip_tyre_and_rejects_an_unknown_one(task):
    env = load("f1tenth", task, task_kwargs={"random": 0})
    names = [env.physics.model.joint(j).name for j in range(env.physics.model.njnt)]
    assert {"slip_front_left", "slip_front_right", "slip_rear_left", "slip_rear_right"} <= set(names)
    rigid = load("f1tenth", task, task_kwargs={"random": 0, "tyre": "rigid"})
    assert not any(rigid.physics.model.joint(j).name.startswith("slip_") for j in range(rigid.physics.model.njnt))
    with pytest.raises(ValueError, match="tyre"):
        load("f1tenth", task, task_kwargs={"tyre": "soft"})


def test_gymnasium_lane_id_runs_the_slip_car_by_default_and_takes_the_tyre():
    env = gymnasium.make("pgmj/F1TenthLane-v0")
    names = [env.unwrapped.physics.model.joint(j).name for j in range(env.unwrapped.physics.model.njnt)]
    env.close()
    assert "slip_rear_left" in names
    rigid = gymnasium.make("pgmj/F1TenthLane-v0", tyre="rigid")
    names = [rigid.unwrapped.physics.model.joint(j).name for j in range(rigid.unwrapped.physics.model.njnt)]
    rigid.close()
    assert "slip_rear_left" not in names


def test_windowed_nearest_sample_is_the_whole_lines_nearest():
    track = f1tenth.Lane(random=0).track
    rng = np.random.default_rng(0)
    hint = 0
    for _ in range(400):  # a walk along the lane, up to 0.4 m off it, with a jump now and then
        hint_true = (hint + int(rng.integers(0, 6))) % len(track.points)
        if rng.random() < 0.05:
            hint_true = int(rng.integers(len(track.points)))
        normal = np.array((-track.tangent[hint_true, 1], track.tangent[hint_true, 0]))
        xy = track.points[hint_true] + rng.uniform(-0.4, 0.4) * normal
        d = xy - track.points
        assert track.nearest(xy, hint) == int(np.argmin(d[:, 0] ** 2 + d[:, 1] ** 2)) == track.nearest(xy)
        hint = track.nearest(xy, hint)


def test_the_lane_is_drawn_by_two_visual_meshes_that_touch_nothing():
    env = load("f1tenth", "lane", task_kwargs={"random": 0})
    model = env.physics.model
    for name in ("track_edge", "track_centre"):
        geom = model.geom(name)
        assert geom.contype[0] == 0 and geom.conaffinity[0] == 0
    assert model.ngeom < 20  # not one geom per dash: each costs every physics step
