"""The study: the analogy's numbers, the transfer mapping, the runners, and a whole tiny study with resume."""

import dataclasses
import importlib.util
import math
import os

import numpy as np
import pytest

from pgmj.study import PLAN, Budget, analogy, report, runner, study, transfer
from pgmj.tasks import cartpole, f1tenth, load
from pgmj.train import TrainConfig

TINY = Budget(seeds=1,
              episodes={"cartpole/balance_v0": 4, "cartpole/balance": 3, "cartpole/balance_continuous": 3,
                        "f1tenth/lane": 2, "f1tenth/lane_continuous": 2},
              transfer_episodes=2, evaluation_episodes=1,
              validation_args={"cartpole": ["--starts", "3", "--episodes", "5"],
                               "car": ["--quick", "--fuzz-steps", "50"],
                               "video": ["--width", "160", "--height", "120", "--seconds", "0.5"]},
              video_seconds=0.3)


@pytest.fixture(scope="module")
def measured():
    result = analogy.measure()
    print("\n" + analogy.format_analogy(result))
    return result


def test_mujoco_pole_linearisation_matches_gyms_equations(measured):
    np.testing.assert_allclose(measured.pole_a_mujoco, measured.pole_a_gym, atol=2e-4)
    np.testing.assert_allclose(measured.pole_b_mujoco, measured.pole_b_gym, atol=2e-5)
    unstable = max(measured.pole_eig_mujoco.real)
    assert unstable == pytest.approx(max(measured.pole_eig_gym.real), rel=1e-3)
    assert unstable == pytest.approx(3.972, abs=0.01)


def test_car_lane_dynamics_are_marginal_and_match_the_bicycle_drift(measured):
    assert np.all(np.abs(measured.car_eig_lane_mujoco.real) < 0.05)
    assert max(z.real for z in measured.car_eig_full_mujoco) < 0.05  # nothing unstable in the full state
    # e_y integrates e_ψ at the speed: A[0, 1] = v·τ, as the kinematic bicycle says
    assert measured.car_a2_mujoco[0, 1] == pytest.approx(measured.car_a2_bicycle[0, 1], rel=0.02)
    assert measured.car_b2_mujoco[1, 0] > 0  # left steer raises the heading error, as in the bicycle


def test_same_impulse_pole_falls_car_heading_holds(measured):
    t, theta, psi, e_y = measured.impulse
    assert abs(theta[-1]) > cartpole.GYM.theta_threshold
    assert abs(psi[-1]) < 0.05 and abs(psi[-1] - psi[len(psi) // 2]) < 1e-3
    assert abs(e_y[-1]) > abs(e_y[len(e_y) // 2])


def test_cartpole_view_scales_the_lane_state_and_maps_force_to_steer():
    env = load("f1tenth", "lane_continuous", task_kwargs={"random": 0})
    view = transfer.CartPoleView(env)
    timestep = view.reset()
    lane_state = env.task.lane_state(env.physics)
    limits = np.array([cartpole.GYM.x_threshold / 0.4] * 2 + [cartpole.GYM.theta_threshold / 0.5] * 2)
    np.testing.assert_allclose(timestep.observation["state"], lane_state * limits, rtol=1e-9)
    assert view.action_spec().maximum == cartpole.GYM.force_mag
    assert view._steer_per_newton * cartpole.GYM.force_mag == pytest.approx(-f1tenth.CAR.steer_max)
    with pytest.raises(ValueError):
        view.step([11.0])


def test_a_stabilising_linear_cartpole_law_keeps_the_lane_through_the_view():
    class Linear:  # all gains positive: push +x (steer right) when any state is positive
        def act(self, observation, greedy=True):
            return int(np.dot([1.0, 1.5, 20.0, 3.0], observation["state"]) > 0)
    assert min(transfer.evaluate(Linear(), "f1tenth/lane", episodes=2, scale="identity")) == 500


def test_verdict_reads_confidence_intervals():
    rows = [{"agent": "a", "start": "finetune", "first10": (400.0, 10.0), "last10": (450.0, 10.0)},
            {"agent": "a", "start": "scratch", "first10": (100.0, 10.0), "last10": (445.0, 10.0)}]
    text = report.verdict(rows)
    assert "helps in the first 10" in text and "no significant difference by the last 10" in text


def test_a_failing_run_is_reported_and_the_others_finish(tmp_path):
    blocker = tmp_path / "blocked"
    blocker.write_text("not a run folder")
    good = TrainConfig(task="cartpole/balance_v0", agent="linear-reinforce", episodes=2)
    results = runner.run_jobs([(good, blocker), (good, tmp_path / "good")], workers=1)
    assert not results[0]["ok"] and "FileExistsError" in results[0]["error"]
    assert results[1]["ok"] and results[1]["summary"]["episodes"] == 2


def test_tiny_study_writes_every_section_and_resumes_without_redoing_runs(tmp_path):
    out = tmp_path / "study"
    path = study.run_study(out, TINY, 1, "local", 2, None, tmp_path / "videos", quick=True)
    text = path.read_text()
    for heading in ("## Episodes to solve", "## The analogy, measured", "## Transfer from cart-pole to car",
                    "### Zero-shot", "### Fine-tuning", "## Validation", "validate car", "validate video",
                    "## Videos of the best policies", "Machine:", "Versions:"):
        assert heading in text, heading
    assert "FAILED" not in text
    assert len(list((tmp_path / "videos").glob("*.mp4"))) == 2
    metrics = sorted(out.glob("runs/**/metrics.csv"))
    assert len(metrics) == sum(len(agents) for _, _, agents in PLAN) + 4  # the plan's runs, the transfer pairs
    stamps = {p: p.stat().st_mtime_ns for p in metrics}
    os.utime(path, ns=(0, 0))
    study.run_study(out, TINY, 1, "local", 1, None, tmp_path / "videos", quick=True)
    assert {p: p.stat().st_mtime_ns for p in metrics} == stamps  # finished runs were not redone
    assert path.stat().st_mtime_ns > 0


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray is not installed (pip install 'pgmj[ray]')")
def test_ray_backend_matches_local(tmp_path):
    import ray
    configs = [TrainConfig(task="cartpole/balance_v0", agent="actor-critic", seed=s, episodes=3) for s in (0, 1)]
    local = runner.run_jobs([(c, tmp_path / f"local{c.seed}") for c in configs], workers=1)
    os.environ.pop("RAY_ADDRESS", None)
    try:
        remote = runner.run_jobs([(c, tmp_path / f"ray{c.seed}") for c in configs], backend="ray", workers=2)
    finally:
        ray.shutdown()
    for a, b in zip(local, remote):
        assert a["ok"] and b["ok"]
        la = [line.split(",")[:5] for line in (tmp_path / os.path.basename(a["folder"]) / "metrics.csv").read_text().splitlines()]
        lb = [line.split(",")[:5] for line in (tmp_path / os.path.basename(b["folder"]) / "metrics.csv").read_text().splitlines()]
        assert la == lb


def test_unknown_backend_is_refused():
    with pytest.raises(ValueError, match="backend"):
        runner.run_jobs([], backend="slurm")


def test_budget_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        TINY.seeds = 3
