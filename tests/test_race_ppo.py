"""scripts/cleanrl_ppo.py on the race: CleanRL's continuous PPO trained on the train tracks only, its state_dict
saved with the observation statistics, and the greedy evaluation beside the tuned pure pursuit on the test tracks."""

import csv
import importlib.util
import json
import math
import pathlib

import gymnasium
import numpy as np
import pytest
import torch

from pgmj.tasks.race import TEST_TRACKS, TRAIN_TRACKS

SCRIPT = pathlib.Path(__file__).resolve().parents[1] / "scripts" / "cleanrl_ppo.py"


@pytest.fixture(scope="module")
def cleanrl_ppo():
    spec = importlib.util.spec_from_file_location("cleanrl_ppo", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_tracks_flag_picks_a_split_or_names_and_rejects_others(cleanrl_ppo):
    assert cleanrl_ppo.race_tracks("train") == TRAIN_TRACKS
    assert cleanrl_ppo.race_tracks("test") == TEST_TRACKS
    assert cleanrl_ppo.race_tracks("birch,ivy") == ("birch", "ivy")
    assert cleanrl_ppo.race_tracks("seeds:1000-1002") == (1000, 1001, 1002)
    for bad in ("monza", "", "birch,monza"):
        with pytest.raises(SystemExit, match="--tracks must be"):
            cleanrl_ppo.race_tracks(bad)
    with pytest.raises(SystemExit, match="two integers"):
        cleanrl_ppo.race_tracks("seeds:9-3")
    with pytest.raises(SystemExit, match=r"test tracks' seeds \[107, 108\]"):  # ginkgo's and hazel's
        cleanrl_ppo.race_tracks("seeds:100-108")


def test_box_actions_map_from_the_unit_cube_onto_the_bounds(cleanrl_ppo):
    space = gymnasium.spaces.Box(np.array([-9.51, -0.4189]), np.array([9.51, 0.4189]), dtype=np.float64)
    mapped = cleanrl_ppo.env_actions(np.array([[-1.0, 1.0], [0.0, 0.5], [3.0, -7.0]]), space)
    assert np.allclose(mapped, [[-9.51, 0.4189], [0.0, 0.5 * 0.4189], [9.51, -0.4189]])
    assert space.contains(mapped[0]) and space.contains(mapped[2])  # clipped into the bounds, not a ulp out


def test_race_envs_drive_the_train_tracks_only(cleanrl_ppo):
    args = cleanrl_ppo.parse_args(["--env-id", "pgmj/F1TenthRace-v0", "--num-envs", "8"])
    envs, tracks = cleanrl_ppo.make_envs(args)
    assert tracks == [TRAIN_TRACKS[i % len(TRAIN_TRACKS)] for i in range(8)]
    driven = {env.unwrapped.task.track.length for env in envs.unwrapped.envs}
    from pgmj.tasks.race import race_track

    assert driven == {race_track(name).length for name in TRAIN_TRACKS}
    assert envs.single_observation_space.shape == (16,) and envs.single_action_space.shape == (2,)
    envs.close()


def test_two_updates_on_the_race_save_a_loadable_agent_and_evaluate_lap_times(cleanrl_ppo, tmp_path, capsys):
    """A 2-update run: the curve holds train-track episodes, the state_dict loads with weights_only=True and acts
    on raw observations, and the evaluation's JSON holds both policies' laps on every test track, its medians
    recomputed from its rows (an unfinished lap the slowest)."""
    paths = {name: tmp_path / f"race.{name}" for name in ("pt", "json", "csv")}
    cleanrl_ppo.main(["--env-id", "pgmj/F1TenthRace-v0", "--num-envs", "6", "--num-steps", "64",
                      "--total-timesteps", "768", "--num-minibatches", "2", "--update-epochs", "1", "--ent-coef", "0",
                      "--save", str(paths["pt"]), "--evaluate", str(paths["json"]), "--curve", str(paths["csv"])])
    out = capsys.readouterr().out
    assert out.count("SPS:") == 2 and "median lap 1" in out

    with open(paths["csv"]) as file:
        episodes = list(csv.DictReader(file))
    assert episodes and {row["track"] for row in episodes} <= set(TRAIN_TRACKS)

    state = torch.load(paths["pt"], weights_only=True)
    assert state["actor_logstd"].shape == (1, 2) and state["obs_mean"].shape == (16,)
    assert not torch.all(state["obs_var"] == 1.0)  # the normaliser's statistics, not the initial ones
    agent = cleanrl_ppo.ContinuousAgent(16, 2)
    agent.load_state_dict(state)
    action = agent.greedy(np.zeros((3, 16)))
    assert action.shape == (3, 2) and np.all(np.abs(action) <= 1.0)

    result = json.loads(paths["json"].read_text())
    again = tmp_path / "again.json"  # the saved agent, loaded and evaluated alone, drives the same laps
    cleanrl_ppo.main(["--env-id", "pgmj/F1TenthRace-v0", "--load", str(paths["pt"]), "--total-timesteps", "0",
                      "--evaluate", str(again)])
    assert json.loads(again.read_text())["rows"] == result["rows"]
    assert result["steps"] == 768 and result["tracks"] == list(TEST_TRACKS)
    for policy in ("ppo", "pure_pursuit"):
        rows = result["rows"][policy]
        assert [row["track"] for row in rows] == list(TEST_TRACKS)
        for row in rows:
            assert len(row["lap_times"]) == row["laps"] <= 2 and all(t > 0 for t in row["lap_times"])
            assert row["off_track"] == (row["laps"] < 2 and row["time"] < 60.0 - 0.02)
        for lap in (0, 1):
            times = [r["lap_times"][lap] if r["laps"] > lap else math.inf for r in rows]
            median = result["median_lap_times"][policy][lap]
            assert (median if median is not None else math.inf) == float(np.median(times))
    pursuit = result["rows"]["pure_pursuit"]
    print("pure pursuit's first laps:", [r["lap_times"][:1] for r in pursuit])
    assert sum(r["laps"] for r in pursuit) >= 3  # the tuned baseline laps most test tracks


def test_a_loaded_agent_resumes_its_observation_statistics(cleanrl_ppo):
    args = cleanrl_ppo.parse_args(["--env-id", "pgmj/F1TenthRace-v0", "--num-envs", "2"])
    envs, _ = cleanrl_ppo.make_envs(args)
    agent = cleanrl_ppo.ContinuousAgent(16, 2)
    agent.obs_mean.copy_(torch.arange(16.0))
    agent.obs_var.fill_(4.0)
    agent.obs_count.fill_(1e5)
    cleanrl_ppo.resume_statistics(agent, envs)
    envs.reset(seed=0)
    statistics = cleanrl_ppo.observation_normaliser(envs)
    print(f"normaliser after one reset: count {statistics.count}, mean[3] {statistics.mean[3]:.4f}")
    assert statistics.count == 1e5 + 2 and abs(statistics.mean[3] - 3.0) < 1e-3  # resumed, then 2 observations more
    envs.close()
    with pytest.raises(SystemExit, match="race ids"):
        cleanrl_ppo.main(["--env-id", "pgmj/CartPole-v1", "--evaluate", "x.json"])


def test_a_corrupt_load_is_one_sentence(cleanrl_ppo, tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(SystemExit, match=r"^--load .*bad\.pt: .* is corrupt or truncated and cannot be loaded"):
        cleanrl_ppo.main(["--env-id", "pgmj/F1TenthRace-v0", "--num-envs", "1", "--load", str(bad),
                          "--total-timesteps", "0"])


def test_curve_table_bins_episodes_by_step():
    spec = importlib.util.spec_from_file_location("race_curve", SCRIPT.parent / "race_curve.py")
    race_curve = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(race_curve)
    rows = [{"global_step": "100", "progress_m": "10.0", "laps": "0", "off_track": "True", "length": "100"},
            {"global_step": "200", "progress_m": "70.0", "laps": "1", "off_track": "True", "length": "500"},
            {"global_step": "400", "progress_m": "130.0", "laps": "2", "off_track": "False", "length": "900"}]
    table = race_curve.curve_table(rows, bins=2, control_timestep=0.02).splitlines()
    print("\n".join(table))
    assert table[2] == "| 0k–0k | 2 | 40.0 | 0.50 | 0.00 | 1.00 | 6.67 |"  # 80 m over 600 steps of 20 ms
    assert table[3] == "| 0k–0k | 1 | 130.0 | 1.00 | 1.00 | 0.00 | 7.22 |"
    assert len(table) == 4
