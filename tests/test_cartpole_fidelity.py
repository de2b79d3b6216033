"""The MJCF cart-pole is Gym's CartPole system: trajectories and terminations match the equations."""

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from pgmj import cli
from pgmj.tasks import cartpole, model_path
from pgmj.checks import cartpole as reference
from pgmj.checks.goals import exit_status


@pytest.fixture(scope="module")
def report():
    result = reference.validate(starts=100, steps=50, episodes=200, seed=0)
    print("\n" + reference.format_report(result))
    return result


def test_every_goal_passes_on_the_shipped_model(report):
    assert exit_status(reference.verdicts(report)) == 0, [v.word for v in reference.verdicts(report)]


def test_mjcf_trajectories_match_gym_equations_within_10x_the_measured_error(report):
    # Measured with this fixture's problem (100 starts x 50 steps, seed 0): 2.2e-8 m and 3.0e-7 rad.
    assert report.max_abs_dx_mujoco <= 2.2e-7, f"max |dx| = {report.max_abs_dx_mujoco:.3e} m"
    assert report.max_abs_dtheta_mujoco <= 3.0e-6, f"max |dθ| = {report.max_abs_dtheta_mujoco:.3e} rad"


def test_mjcf_termination_step_matches_gym_equations_in_every_random_episode(report):
    assert report.termination_agreement_mujoco == 1.0, report  # measured: 200 of 200


def test_the_check_fails_a_copy_of_the_model_with_g_9_81(tmp_path, capsys):
    xml = model_path("cartpole.xml").read_text()
    assert xml.count('gravity="0 0 -9.8"') == 1
    broken = tmp_path / "cartpole-g9.81.xml"
    broken.write_text(xml.replace('gravity="0 0 -9.8"', 'gravity="0 0 -9.81"'))
    argv = ["validate", "cartpole", "--starts", "20", "--episodes", "20"]
    assert cli.main([*argv, "--model", str(broken)]) == 1
    rows = [line for line in capsys.readouterr().out.splitlines() if "MuJoCo vs RK4" in line]
    assert len(rows) == 2 and all(row.endswith("| FAIL |") for row in rows), rows
    assert cli.main([*argv, "--model", str(model_path("cartpole.xml"))]) == 0  # the same check, the real model
    assert "3 of 3 goals PASS" in capsys.readouterr().out


def test_a_missing_model_file_is_one_clear_error(tmp_path, capsys):
    assert cli.main(["validate", "cartpole", "--model", str(tmp_path / "none.xml")]) == 2
    assert "is not a file" in capsys.readouterr().err


def test_gym_constants_are_gymnasiums_own():
    # An independent source for `GYM`: the constants of Gymnasium's CartPoleEnv itself.
    from gymnasium.envs.classic_control.cartpole import CartPoleEnv

    gym, c = CartPoleEnv(), cartpole.GYM
    assert (c.gravity, c.masscart, c.masspole, c.length, c.force_mag, c.tau, c.x_threshold) == (
        gym.gravity, gym.masscart, gym.masspole, gym.length, gym.force_mag, gym.tau, gym.x_threshold)
    assert c.theta_threshold == gym.theta_threshold_radians
    starts = np.array([gym.reset(seed=seed)[0] for seed in range(200)])  # uniform in ±start_range
    assert np.abs(starts).max() <= c.start_range < np.abs(starts).max() + 1e-3


def test_gym_euler_is_measurably_inexact(report):
    # Gym's own 0.02 s Euler is what the paper's numbers came from; it is far from the fine solution.
    assert report.max_abs_dtheta_gym_euler > 1e3 * report.max_abs_dtheta_mujoco


def test_fine_reference_converges():
    start, forces = reference._random_problem(5, 20, seed=3)
    fine = reference.rk4_rollout(start, forces, dt=1e-4)
    finer = reference.rk4_rollout(start, forces, dt=5e-5)
    assert np.abs(fine - finer).max() < 2e-13  # measured 1.6e-14: RK4's error at 1e-4 s is at round-off


def test_gym_state_derivative_signs():
    # A pole leaning toward +x falls further toward +x; a push toward +x tips it back.
    lean = reference.gym_state_derivative(np.array([0.0, 0.0, 0.1, 0.0]), 0.0)
    assert lean[3] > 0
    push = reference.gym_state_derivative(np.zeros(4), 10.0)
    assert push[1] > 0 and push[3] < 0


def test_mjcf_constants_are_gyms():
    env = cartpole.balance()
    model = env.physics.model
    c = cartpole.GYM
    assert tuple(model.opt.gravity) == (0.0, 0.0, -c.gravity)
    assert model.nq == 2 and model.nv == 2
    assert [model.joint(i).name for i in range(2)] == ["slider", "hinge"]
    assert model.body("cart").mass[0] == pytest.approx(c.masscart)
    assert model.body("pole").mass[0] == pytest.approx(c.masspole)
    # Thin uniform rod of length 2l about its centre: m(2l)^2/12; centre of mass at l above the hinge.
    assert model.body("pole").inertia[1] == pytest.approx(c.masspole * (2 * c.length) ** 2 / 12)
    assert model.body("pole").ipos[2] == pytest.approx(c.length)
    assert tuple(model.actuator("push").ctrlrange) == (-c.force_mag, c.force_mag)
    assert env.control_timestep() == pytest.approx(c.tau)
    assert model.dof_damping.tolist() == [0.0, 0.0] and model.dof_frictionloss.tolist() == [0.0, 0.0]
    assert model.dof_armature.tolist() == [0.0, 0.0]
    assert model.opt.integrator == 1 or model.opt.integrator.name == "mjINT_RK4"  # noqa: PLR1714


def test_mjcf_has_cameras_and_a_track_longer_than_termination():
    model = cartpole.balance().physics.model
    assert {model.camera(i).name for i in range(model.ncam)} >= {"fixed", "follow"}
    rail = ET.parse(model_path("cartpole.xml")).getroot().find(".//geom[@name='rail_front']")
    x_from, *_, x_to = (float(v) for v in rail.get("fromto").split()[:4])
    assert min(-x_from, float(rail.get("fromto").split()[3])) > cartpole.GYM.x_threshold + 0.5


def test_positive_theta_leans_toward_plus_x():
    physics = cartpole.balance().physics
    with physics.reset_context():
        physics.set_gym_state([0.0, 0.0, 0.3, 0.0])
    tip = physics.named.data.site_xpos["tip"]
    assert tip[0] == pytest.approx(math.sin(0.3)) and tip[2] == pytest.approx(math.cos(0.3))
