"""The car linearised with the action as the lane tasks give it, and the closed-loop check of cart-pole policies."""

import numpy as np
import pytest
from dm_env import specs

from pgmj import cli
from pgmj.study import closed_loop, lane_servo, transfer
from pgmj.tasks import cartpole, f1tenth

CAR = f1tenth.CAR


def test_the_discrete_action_is_the_steering_rate_rule():
    rates = [lane_servo.rate_of_action(a) for a in (0, 1)]
    print("φ̇ by action", rates)
    assert rates == pytest.approx([CAR.steer_rate_max, -CAR.steer_rate_max], rel=1e-12)
    assert lane_servo.linear_range() == pytest.approx(CAR.steer_rate_max * f1tenth.LANE_CONTROL_TIMESTEP)


def _column_errors(measured, model):
    """Each column's largest difference over its largest entry (the simulator's)."""
    return np.abs(measured - model).max(axis=0) / np.abs(measured).max(axis=0)


@pytest.mark.parametrize("speed", [2.0, 4.0])
@pytest.mark.parametrize("action", ["rate", "target"])
def test_the_servo_loop_matches_the_car_tasks_own_step(speed, action):
    """The single-track plant, φ_ref and the wheels' servo against centred differences of the MJCF car's step."""
    j_z, j_u = lane_servo.mujoco_step_jacobian(speed, action=action)
    a_z, b_z = lane_servo.model_step_jacobian(speed, action)
    errors = _column_errors(j_z, a_z)
    # the wheels' φ column of the target task: the new target replaces it, so the simulator's entries are small
    # residues of the servo's pull-back (0.70 rad/s of ė_ψ against the 3.9 of a held φ) and are checked absolutely
    judged = errors if action == "rate" else errors[:4]
    input_error = float(np.abs(j_u - b_z).max() / np.abs(j_u).max())
    print(f"{action} at {speed} m/s: column errors {np.round(errors, 4)}, input {input_error:.4f}")
    # measured: worst column 0.166 (ė_ψ at 4 m/s, the yaw mode: the tyre's relaxation length, which ST has not; 0.085
    # at 2 m/s), input 0.100 at 2 m/s (ė_ψ 0.058 vs 0.064 per rad/s: the model's servo leads the MJCF wheels a
    # little), 0.004 at 4 m/s
    assert judged.max() < 0.2
    assert input_error < 0.15
    if action == "target":
        assert np.abs(j_z[:4, 4] - a_z[:4, 4]).max() < 0.2 * np.abs(j_u).max()


def test_the_rate_loop_is_one_integrator_more_than_the_target_loop():
    a_rate, b_rate, _ = lane_servo.servo_loop(2.0, action="rate")
    a_target, b_target, _ = lane_servo.servo_loop(2.0, action="target")
    tau = f1tenth.LANE_CONTROL_TIMESTEP
    np.testing.assert_allclose(b_rate, b_target * tau, atol=1e-15)  # a rate u for τ moves φ_ref by τ·u
    open_rate = np.sort(lane_servo.continuous_eigenvalues(a_rate).real)[-3:]
    print("the rate loop's three slowest open-loop modes (1/s)", open_rate)
    assert np.abs(open_rate).max() < 1e-9  # e_y, e_ψ's double integrator and φ_ref's integrator
    assert a_target[-1, -1] == 0.0 and a_rate[-1, -1] == 1.0


def _power_iteration_growth(a, steps=6000, skip=2000, seed=0):
    """log of the spectral radius over τ from ‖Aᵏz‖ after `skip` steps of transient (independent of eigvals)."""
    z = np.random.default_rng(seed).normal(size=len(a))
    total = 0.0
    for k in range(steps):
        z = a @ z
        norm = np.linalg.norm(z)
        total += np.log(norm) if k >= skip else 0.0
        z /= norm
    return total / (steps - skip) / f1tenth.LANE_CONTROL_TIMESTEP


@pytest.mark.parametrize("gain", [(-0.3, -0.1, -1.0, -0.03), (1.0, 0.3, 2.0, 0.1)])
def test_closed_loop_eigenvalues_against_a_power_iteration(gain):
    a_cl = lane_servo.closed_loop(3.0, gain, action="target")
    by_eigvals = closed_loop.max_real(3.0, gain, "target")
    by_iteration = _power_iteration_growth(a_cl)
    print(f"K {gain}: max Re λ {by_eigvals:+.4f} (eigvals) vs {by_iteration:+.4f} 1/s (power iteration)")
    assert by_iteration == pytest.approx(by_eigvals, abs=0.05)


def test_a_small_steering_gain_on_the_kinematic_car_has_the_analytic_root():
    """KS, target φ, K only on e_ψ: e_ψ(k+1) ≈ (1 + τ·(v/L)·k)·e_ψ(k), the wheels' servo settling within the step."""
    k, speed, tau = -0.5, 2.0, f1tenth.LANE_CONTROL_TIMESTEP
    values = np.linalg.eigvals(lane_servo.closed_loop(speed, (0.0, 0.0, k, 0.0), "kinematic", "target"))
    expected = 1 + tau * speed / CAR.wheelbase * k
    nearest = values[np.argmin(np.abs(values - expected))]
    print(f"λ_d {nearest:.6f} vs analytic {expected:.6f}")
    assert abs(nearest - expected) < 2e-3  # the servo's ~5 ms lag: measured 1.2e-3


class ScriptedForce:
    """A linear cart-pole controller F = w·(x, ẋ, θ, θ̇), clipped to ±10 N (the continuous view's action)."""

    action_spec = specs.BoundedArray((1,), np.float64, -cartpole.GYM.force_mag, cartpole.GYM.force_mag)

    def __init__(self, weights=(3.0, 1.0, 10.0, 0.3)):
        self.weights = np.asarray(weights)

    def act(self, observation, greedy=True):
        state = observation["state"] if isinstance(observation, dict) else observation
        return np.clip([float(self.weights @ np.asarray(state, float))], -10.0, 10.0)


def test_a_scripted_linear_policy_through_the_view_is_stable_and_its_flip_is_not():
    rows = closed_loop.check(ScriptedForce(), "scripted", episodes=1, pairs=((2.0, ("limits", "flipped")),))
    limits, flipped = rows
    # the view's own mapping: φ = −F/10·0.4189 of F = w·(scale·y)
    scale = transfer.state_scale(f1tenth.Lane(), "limits")
    expected = f1tenth.CARTPOLE_FORCE_SIGN_OF_STEER * CAR.steer_max / cartpole.GYM.force_mag * ScriptedForce().weights * scale
    print("K limits", limits.gain, "expected", expected, "| max Re λ", limits.max_real, flipped.max_real,
          "| returns", limits.greedy_return, flipped.greedy_return)
    np.testing.assert_allclose(limits.gain, expected, rtol=1e-6)
    np.testing.assert_allclose(flipped.gain, -limits.gain, rtol=1e-12)
    # a low gain: its linear loop decides (its high-gain limit, a zero at +1616 1/s, says nothing of it)
    assert limits.stable and limits.either_stable and limits.greedy_return >= transfer.KEEP_LANE
    assert not flipped.stable and not flipped.either_stable and flipped.greedy_return < transfer.KEEP_LANE
    assert closed_loop.agreements(rows) == (2, 2) and closed_loop.agreements(rows, prediction="either") == (2, 2)
    text = closed_loop.format_closed_loop(rows)
    assert "| scripted | flipped | 2 |" in text and "1 of 2 loops are stable" in text


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "ppo"
    assert cli.main(["train", "--task", "cartpole/balance", "--agent", "ppo", "--episodes", "3", "--no-progress",
                     "--criterion", "none", "--out", str(out)]) == 0
    return out


def test_a_trained_discrete_policy_is_checked_from_its_run_folder(tiny_run):
    rows = closed_loop.check_policy(tiny_run, "tiny", episodes=1, pairs=((2.0, ("limits", "flipped")),))
    limits, flipped = rows
    print(closed_loop.format_table(rows))
    assert limits.sampled_return is not None and np.isfinite(limits.gain).all()
    # E[φ̇]'s gain through the flipped view is the limits view's reversed, and so is K·C·B
    np.testing.assert_allclose(flipped.gain, -limits.gain, rtol=1e-9, atol=1e-12)
    assert flipped.fast_sign == pytest.approx(-limits.fast_sign)
    assert np.abs(limits.gain).max() <= 2 * CAR.steer_rate_max / (2 * closed_loop.GAIN_STEP)  # |ΔE[u]| ≤ 6.4 rad/s


def test_the_study_check_finds_solved_runs_and_its_finding_reads_the_counts(tiny_run, tmp_path):
    from pgmj.study import findings
    from pgmj.study.plan import run_folder

    assert closed_loop.study_folders(tmp_path) == ([], 0)
    assert closed_loop.study_check(tmp_path)["loops"] == 0 and findings.closed_loop_finding(None) == ""
    folder = run_folder(tmp_path, "cartpole/balance", "ppo", 0)
    folder.parent.mkdir(parents=True)
    folder.symlink_to(tiny_run, target_is_directory=True)
    assert closed_loop.study_folders(tmp_path) == ([], 1)  # the tiny run did not solve its cart-pole
    part = {"policies": 2, "loops": 4, "agreements": {"linear/greedy": [1, 4], "high-gain/greedy": [3, 4],
                                                      "high-gain/sampled": [2, 2]}}
    text = findings.closed_loop_finding(part)
    print(text)
    assert "in 1 of 4 greedy evaluations" in text and "in 3 of 4 (2 of 2 sampled)" in text and "better than" in text


def test_pgmj_analogy_names_a_missing_policy_folder(tmp_path, capsys):
    assert cli.main(["analogy", "--policies", str(tmp_path / "none")]) == 2
    assert "--policies: no run folder at" in capsys.readouterr().err


def test_eigenvalues_print_no_signed_zeros():
    """The report's eigenvalue lists (`analogy.format_eigenvalues`): rounded to the printed digits before the sign,
    so a marginal mode of −4e-4 reads +0.000, and an imaginary part that rounds to 0 is left out."""
    from pgmj.study.analogy import format_eigenvalues

    text = format_eigenvalues([complex(1e-5, 1e-5), complex(-4e-4, -1e-5), complex(-24.05, 0), complex(-1.2, 3.4567)])
    print(text)
    assert text == "+0.000, +0.000, -1.200+3.457j, -24.050" and "-0.000" not in text
