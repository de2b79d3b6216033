"""pgmj.study.race_policies: the study's race PPO seeds (training jobs of its plan, in seeds.csv with their world),
judged on held-out tracks disjoint from the train tracks beside the baseline; each policy's laps finished (Wilson),
its lap / floor IQM over finished laps only (bootstrap), the declared goal judged; `pgmj study --tracks DIR`."""

import math
from pathlib import Path

import numpy as np
import pytest

from pgmj.checks.car_measure import SMOOTHING, lateral_acceleration
from pgmj.study import plan, race_policies
from pgmj.study import seeds as seeds_file
from pgmj.tasks.race import (EVALUATION_STARTS, HELD_OUT_TRACKS, RACE_LAPS, RACE_TRACKS, TEST_TRACKS, TRAIN_TRACKS,
                             race_track)
from pgmj.training.stats import wilson_ci


def test_at_least_10_held_out_tracks_none_a_train_track_nor_the_same_course():
    assert len(HELD_OUT_TRACKS) >= 10 and len(set(HELD_OUT_TRACKS)) == len(HELD_OUT_TRACKS)
    assert not set(HELD_OUT_TRACKS) & set(TRAIN_TRACKS) and set(TEST_TRACKS) <= set(HELD_OUT_TRACKS)
    assert set(HELD_OUT_TRACKS) | set(TRAIN_TRACKS) == set(RACE_TRACKS)
    seeds = [RACE_TRACKS[name] for name in RACE_TRACKS]
    assert len(set(seeds)) == len(seeds)  # no held-out track is a train track under another name
    lengths = {name: round(race_track(name).length, 6) for name in TRAIN_TRACKS + HELD_OUT_TRACKS}
    assert len(set(lengths.values())) == len(lengths), lengths  # and no two generate the same course
    assert len(EVALUATION_STARTS) == 5 and max(abs(e_y) for e_y, _ in EVALUATION_STARTS) == 0.3


def test_the_full_budget_trains_5_race_seeds_a_world_as_training_jobs_of_the_plan_on_the_train_tracks():
    for budget, seeds in ((plan.FULL, 5), (plan.QUICK, 2)):
        jobs = [(c, f) for c, f in plan.training_jobs(Path("OUT"), budget, budget.seeds)
                if c.task in ("f1tenth/race", "bicycle/race")]
        assert set(budget.race_worlds) == {"mujoco", "ks", "stl"}
        assert len(jobs) == 3 * budget.race_seeds and budget.race_seeds >= seeds
        for config, folder in jobs:
            # a fixed budget, every checkpoint's policy kept for the selection on the train tracks
            assert (config.agent, config.preset, config.criterion, config.until_solved) == ("ppo", "race", "laps", False)
            assert config.keep_policies and config.checkpoint_every == budget.race_checkpoint_every
            assert config.task_kwargs["track"] == "train" and config.episodes == budget.race_episodes
            world = {"f1tenth/race": "mujoco"}.get(config.task) or config.task_kwargs["model"]
            assert folder == plan.race_folder(Path("OUT"), world, config.seed)
        assert budget.race_episodes // budget.race_checkpoint_every >= 2  # something to choose among
    assert race_policies.held_out_tracks(plan.FULL) == list(HELD_OUT_TRACKS)
    assert race_policies.evaluation_starts(plan.FULL) == [0, 1, 2, 3, 4]
    assert plan.QUICK.race_episodes < 100 and len(race_policies.held_out_tracks(plan.QUICK)) == 4


def test_seeds_csv_gives_each_runs_world_and_reads_a_file_written_before_the_column(tmp_path):
    from pgmj.training.config import TrainConfig

    jobs = [(TrainConfig(task="f1tenth/race", agent="ppo:race", task_kwargs={"track": "train"}, criterion="laps"), "a"),
            (TrainConfig(task="gym:CartPole-v0", agent="ppo"), "b"),
            (TrainConfig(task="bicycle/lane", agent="ppo", task_kwargs={"model": "ks"}), "c")]
    summary = {"solved": True, "episodes_to_solve": 7, "evaluation": {"mean": 100.0}}
    rows = seeds_file.rows_from_runs(jobs, {"a": summary, "b": summary, "c": summary})
    seeds_file.write(tmp_path, rows)
    assert [r["world"] for r in seeds_file.read(tmp_path)] == ["mujoco", "gym", "bicycle:ks"]
    assert seeds_file.world_of("f1tenth/lane", {"tyre": "rigid"}) == "mujoco:rigid"
    (tmp_path / "seeds.csv").write_text("task,agent,preset,seed,cap,episodes_to_solve,solved,greedy_return\n"
                                        "cartpole/balance,ppo,default,0,560,120,1,500.0\n")
    (old,) = seeds_file.read(tmp_path)
    assert old["world"] == "mujoco" and old["episodes_to_solve"] == 120


def test_seeds_csv_adds_the_later_sections_runs_once_each_and_select_reads_the_plans_only(tmp_path):
    import json

    from pgmj.training.config import TrainConfig

    def job(kind, task="f1tenth/lane", seed=0, **fields):
        folder = plan.run_folder(tmp_path, task, "ppo", seed, kind)
        folder.mkdir(parents=True)
        (folder / "summary.json").write_text(json.dumps({"solved": kind != "cross", "episodes_to_solve": 5 + seed,
                                                         "evaluation": {"mean": 1.0}}))
        return TrainConfig(task=task, agent="ppo", seed=seed, **fields), folder

    trained = [job("train", seed=s) for s in (0, 1)]
    seeds_file.write(tmp_path, seeds_file.rows_from_runs(trained, {str(f): json.loads((f / "summary.json").read_text())
                                                                   for _, f in trained}, tmp_path))
    later = [job("finetune"), job("cross", "bicycle/lane", task_kwargs={"model": "ks"})]
    later.append((TrainConfig(task="f1tenth/lane", agent="ppo", seed=7), tmp_path / "runs" / "scratch" / "never-ran"))
    seeds_file.add_runs(tmp_path, later)
    seeds_file.add_runs(tmp_path, later)  # again: the same rows, not twice
    rows = seeds_file.read(tmp_path)
    assert [r["run"] for r in rows] == ["runs/train/f1tenth-lane/ppo/seed0", "runs/train/f1tenth-lane/ppo/seed1",
                                        "runs/finetune/f1tenth-lane/ppo/seed0", "runs/cross/bicycle-lane/ppo/seed0"]
    assert rows[3]["world"] == "bicycle:ks" and not rows[3]["solved"]
    assert [r["run"] for r in seeds_file.select(rows, "f1tenth/lane", "ppo")] == [r["run"] for r in rows[:2]]


def row(track, start, lap_times, floor=(10.0, 9.0)):
    ratios = [t / (floor[0] if k == 0 else floor[1]) for k, t in enumerate(lap_times)]
    return {"track": track, "start": start, "laps": len(lap_times), "lap_times": lap_times,
            "off_track": len(lap_times) < RACE_LAPS, "left_track": None, "finished": len(lap_times) == RACE_LAPS,
            "floor": {"from_rest": floor[0], "flying": floor[1]}, "ratios": ratios}


def test_each_policys_laps_finished_has_a_wilson_ci_and_unfinished_laps_are_counted_never_timed():
    rows = [row("a", 0, [10.5, 9.45]), row("a", 1, [11.5, 9.9]), row("b", 0, [10.2]), row("b", 1, [])]
    stats = race_policies.policy_stats(rows)
    print(stats)
    assert (stats["starts"], stats["attempted"], stats["finished"], stats["unfinished"]) == (4, 8, 5, 3)
    assert stats["finished_ci"] == pytest.approx(list(wilson_ci(5, 8)))
    # the IQM of the 5 finished laps' ratios (1.05, 1.05, 1.15, 1.10, 1.02): trim ⌊5/4⌋ = 1 each end
    assert stats["iqm"] == pytest.approx(np.mean([1.05, 1.05, 1.10]))
    assert stats["iqm_ci"][0] <= stats["iqm"] <= stats["iqm_ci"][1] and stats["iqm_ci"][1] <= 1.15
    assert (stats["within_goal"], stats["within_best"]) == (1, 1)  # only a's start 0 has both laps within 1.05
    assert race_policies.policy_stats(rows, ["b"])["finished"] == 1
    none = race_policies.policy_stats([row("a", 0, [])])
    assert none["iqm"] is None and none["finished"] == 0 and none["unfinished"] == RACE_LAPS


def ppo(name, rows):
    return {"name": name, "kind": "ppo", "held_out": race_policies.policy_stats(rows)}


def test_the_goal_is_judged_on_the_ppo_seeds_against_the_declared_ratios():
    assert (race_policies.GOAL_SHARE, race_policies.GOAL_RATIO, race_policies.BEST_SEED_RATIO) == (0.95, 1.10, 1.05)
    fast = [row("a", k, [10.4, 9.3]) for k in range(20)]  # 1.04 and 1.033: within both
    slow = [row("a", k, [10.9, 9.6]) for k in range(20)]  # 1.09 and 1.067: within 1.10 only
    goal = race_policies.judge([ppo("PPO seed 0", slow), ppo("PPO seed 1", fast),
                                {"name": "racing-line", "kind": "driver", "held_out": {}}])
    assert goal["met"] and goal["share"] == 1.0 and goal["best"] == "PPO seed 1" and goal["best_met"]
    one_off = slow[:19] + [row("a", 19, [10.9])]
    goal = race_policies.judge([ppo("PPO seed 0", one_off), ppo("PPO seed 1", slow)])
    assert goal["share"] == pytest.approx(39 / 40) and goal["met"] and not goal["best_met"]
    two_off = [row("a", k, [12.0, 9.0]) for k in range(3)] + slow[3:]
    goal = race_policies.judge([ppo("PPO seed 0", two_off)])
    assert goal["share"] == pytest.approx(17 / 20) and not goal["met"]
    assert "85% of the PPO seeds' starts within 1.10× the floor (not met; goal ≥ 95%)" in race_policies.goal_words(goal)
    assert race_policies.judge([]) is None and "undecided" in race_policies.goal_words(None)


def fake_drive(driver, track, starts, record=False):
    """A driver's rows without driving: PPO seed 0 laps at 1.08 / 1.06 × the floor, seed 1 leaves on lap 2 from
    start 1, the drivers lap at 1.2 ×."""
    rows = []
    for start in starts:
        if driver["kind"] == "ppo":
            times = [10.8, 9.54] if driver["run"].endswith("seed0") or start != 1 else [10.8]
        else:
            times = [12.0, 10.8]
        rows.append(row(race_policies.track_name(track), start, times))
    return {"rows": rows, "path": [[0.0, 0.0], [1.0, 1.0]] if record else []}


def fake_runs(tmp_path, budget):
    import json

    for config, folder in plan.race_jobs(tmp_path, budget):
        folder.mkdir(parents=True)
        (folder / "policy.pt").write_bytes(b"")
        (folder / "summary.json").write_text(json.dumps({"episodes": 300, "episodes_to_solve": 280, "solved": True,
                                                         "wall_time": 90.0, "evaluation": {"mean": 100.0}}))
        (folder / "metrics.csv").write_text("episode,length\n" + "".join(f"{k},1000\n" for k in range(300)))


def test_the_section_judges_every_seed_and_the_baseline_on_the_held_out_tracks_and_the_maps(tmp_path, monkeypatch):
    from pgmj.study import findings
    from pgmj.tasks.track import Track

    budget = plan.Budget(seeds=1, episodes={}, transfer_episodes=1, evaluation_episodes=1, validation_args={},
                         video_seconds=1.0, race_seeds=2, race_tracks=3, race_controls=True)
    fake_runs(tmp_path, budget)
    monkeypatch.setattr(race_policies, "drive", fake_drive)
    monkeypatch.setattr(race_policies, "_training", lambda folder, out: {
        "run": folder.relative_to(out).as_posix(), "episodes": 300, "steps": 300_000, "wall_time": 90.0,
        "solved_at": 280, "train_greedy": 100.0})
    csv = tmp_path / "maps" / "road_course.csv"
    csv.parent.mkdir()
    csv.write_text(race_track("kapok").csv_text())
    maps = race_policies.map_tracks(csv.parent)
    section = race_policies.section(tmp_path, budget, maps, workers=1)
    names = [p["name"] for p in section["policies"]]
    assert names == ["PPO seed 0", "PPO seed 1", "racing-line", "linear-rule", "centreline-pure-pursuit"]
    assert section["tracks"] == list(HELD_OUT_TRACKS[:3]) and section["maps"] == ["road_course"]
    seed0, seed1 = section["policies"][:2]
    assert [r["track"] for r in seed0["rows"]] == [t for t in HELD_OUT_TRACKS[:3] + ("road_course",) for _ in range(5)]
    assert (seed0["held_out"]["finished"], seed1["held_out"]["finished"]) == (30, 27)
    assert seed1["held_out"]["unfinished"] == 3 and seed1["maps"]["finished"] == 9
    assert seed0["held_out"]["iqm"] == pytest.approx(np.mean([1.08] * 15 + [9.54 / 9.0] * 15))
    goal = section["goal"]
    assert goal["share"] == pytest.approx(27 / 30) and not goal["met"]  # 3 of seed 1's 15 starts unfinished
    assert goal["best"] == "PPO seed 0" and not goal["best_met"]  # 1.08 > 1.05
    text = race_policies.finding(section, "race-laps.png")
    print("\n".join(text))
    assert text[0] == f"### {race_policies.TITLE}" and "![laps on ginkgo](race-laps.png)" in text
    assert ("| PPO seed 1 | 27/30 [74%, 97%] | 3 | 1.072 [1.065, 1.079] | 12/15 | 0/15 | 300,000 steps"
            " (90 s, its batch's wall time); laps criterion at episode 280 |") in text
    assert "| racing-line | 30/30 [89%, 100%] | 0 | 1.200 [1.200, 1.200] | 0/15 | 0/15 | baseline |" in text
    assert any(line.startswith("On the maps of `--tracks` (road_course)") for line in text)
    found = findings.race(None, section, tmp_path)
    print(found.verdict)
    assert found.verdict.startswith("race PPO: 90% of the PPO seeds' starts within 1.10× the floor (not met")
    assert found.results["goal"] == goal and found.figure == findings.LAP_TIMES
    assert (tmp_path / findings.LAP_TIMES).is_file()
    assert findings.track_map_figure(section, tmp_path) == findings.RACE_MAP and (tmp_path / findings.RACE_MAP).is_file()
    longest = max((s for line in text + [found.text, found.verdict] for s in line.split(". ")), key=lambda s: len(s.split()))
    assert len(longest.split()) <= 60, longest
    assert Track.from_csv(maps[0]).length == pytest.approx(race_track("kapok").length, rel=1e-3)


def test_pgmj_study_tracks_refuses_a_bad_folder_in_one_sentence_before_any_section(tmp_path, capsys, monkeypatch):
    from pgmj.cli import main
    from pgmj.study import study

    monkeypatch.setattr(study, "run_study", lambda *a, **k: pytest.fail("a section ran"))
    empty, bad = tmp_path / "empty", tmp_path / "bad"
    empty.mkdir(), bad.mkdir()
    (bad / "good.csv").write_text(race_track("kapok").csv_text())
    (bad / "broken.csv").write_text("# x_m, y_m, w_tr_right_m, w_tr_left_m\n1.0, 2.0, 0.5\n")
    for folder, expected in ((tmp_path / "absent", "no such folder"), (empty, "no *.csv file in it"),
                             (bad, "broken.csv is not a usable track")):
        assert main(["study", "--out", str(tmp_path / "never"), "--tracks", str(folder)]) == 2
        err = capsys.readouterr().err
        print(err)
        assert expected in err and err.count("\n") == 1
    assert not (tmp_path / "never").exists()


def test_the_tracks_flag_reaches_the_race_section(tmp_path, monkeypatch):
    from pgmj.cli import main
    from pgmj.study import study

    given = []
    monkeypatch.setattr(study, "run_study", lambda *a, maps=(), **k: given.append(maps) or 1 / 0)
    (tmp_path / "maps").mkdir()
    (tmp_path / "maps" / "b.csv").write_text(race_track("kapok").csv_text())
    (tmp_path / "maps" / "a.csv").write_text(race_track("larch").csv_text())
    with pytest.raises(ZeroDivisionError):
        main(["study", "--out", str(tmp_path / "never"), "--tracks", str(tmp_path / "maps")])
    assert [Path(p).name for p in given[0]] == ["a.csv", "b.csv"]


def test_an_absent_or_earlier_section_gives_no_lines():
    assert race_policies.finding(None) == [] and race_policies.finding({"rows": {}}) == []


def test_lateral_acceleration_on_a_circle_is_v_squared_over_r():
    """`pgmj.checks.car_measure.lateral_acceleration` of CoM positions sampled at the race's 50 Hz, both ways round:
    ±v²/r away from the ends (where np.gradient is one-sided)."""
    speed, radius, dt = 4.0, 2.5, 0.02
    t = np.arange(200) * dt
    omega = speed / radius
    for sign in (1.0, -1.0):
        positions = radius * np.stack([np.sin(omega * t), sign * (1 - np.cos(omega * t))], axis=1)  # sign: left
        inner = lateral_acceleration(positions, dt)[20:-20]
        error = np.max(np.abs(sign * inner / (speed ** 2 / radius) - 1.0))
        print(f"a_y on a circle ({'left' if sign > 0 else 'right'}): {inner.mean():+.4f} m/s² against"
              f" ±v²/r = {speed ** 2 / radius:.4f} (max rel. error {error:.1e}, window {SMOOTHING} s)")
        assert error < 0.01 and not math.isnan(error)  # central differences: 1 − (ωΔt)²/12 per gradient ≈ 0.9983


@pytest.mark.slow  # ~1 min on 2 shared cores: a real 3-episode run, then its greedy policy and the baseline driven
def test_a_trained_seed_and_the_baseline_drive_a_held_out_track(tmp_path):
    from pgmj.training import pool

    budget = plan.Budget(seeds=1, episodes={}, transfer_episodes=1, evaluation_episodes=1, validation_args={},
                         video_seconds=1.0, race_seeds=1, race_episodes=3, race_tracks=1, race_starts=2)
    results = pool.run_jobs(plan.race_jobs(tmp_path, budget), workers=1, description=None, progress=False)
    assert results[0]["ok"], results[0]
    section = race_policies.section(tmp_path, budget, workers=1)
    seed0, baseline = section["policies"]
    assert seed0["episodes"] == 3 and seed0["steps"] > 0 and seed0["run"] == "runs/train/f1tenth-race/ppo-race/seed0"
    assert [r["track"] for r in seed0["rows"]] == ["ginkgo", "ginkgo"]
    assert baseline["held_out"]["finished"] == 2 * RACE_LAPS  # the baseline laps ginkgo from both starts
    assert 1.0 < baseline["held_out"]["iqm"] < 1.35
    assert len(section["paths"]["ginkgo"]["racing-line"]) > 100


def test_a_race_section_cached_for_other_maps_or_by_the_earlier_form_is_made_again(tmp_path):
    import json

    from pgmj.study.study import Sections

    sections = Sections(tmp_path)
    path = sections.folder / "race.json"
    for cached, maps, kept in (({"rows": {}}, [], False), ({"policies": [], "map_files": ["/a.csv"]}, [], False),
                               ({"policies": [], "map_files": ["/a.csv"]}, ["/a.csv"], True),
                               ({"policies": []}, [], True)):
        path.write_text(json.dumps(cached))
        sections.drop_unless("race", lambda c: "policies" in c and c.get("map_files", []) == maps)
        assert path.is_file() == kept, (cached, maps)


def test_driving_a_policy_leaves_torchs_threads_as_it_found_them(monkeypatch):
    # drive sets one torch thread for its 64-wide layers; in the study's own process (one worker) the
    # sections after the race would otherwise train on one thread
    import torch

    seen = []
    monkeypatch.setattr(race_policies, "_drive", lambda *args: seen.append(torch.get_num_threads()) or {"rows": []})
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        race_policies.drive({"kind": "driver", "name": "baseline"}, "ginkgo", [0])
        assert seen == [1] and torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)
