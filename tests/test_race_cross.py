"""pgmj.study.race_cross: each race run's policy chosen among its kept checkpoints on the train tracks only, every
chosen policy on every world, and the fine-tuning's verdict."""

import json
from pathlib import Path

import pytest

from pgmj.study import findings, plan, race_cross, race_policies
from pgmj.study.plan import Budget
from pgmj.tasks.race import HELD_OUT_TRACKS, RACE_LAPS, TRAIN_TRACKS

BUDGET = Budget(seeds=1, episodes={}, transfer_episodes=1, evaluation_episodes=1, validation_args={}, video_seconds=0.1,
                race_seeds=2, race_episodes=300, race_checkpoint_every=100, race_worlds=("mujoco", "ks"),
                race_tracks=3, race_cross_starts=2)

# the lap times (s) a kept policy drives, by its episode: on a 10 s floor, 200 laps fastest, 300 leaves the track
LAPS = {100: [12.0, 11.0], 200: [10.5, 9.5], 300: [10.2]}


def fake_runs(tmp_path):
    for config, folder in plan.race_jobs(tmp_path, BUDGET):
        (folder / "policies").mkdir(parents=True)
        for episode in LAPS:
            (folder / "policies" / f"episode-{episode:06d}.pt").write_bytes(b"")
        (folder / "policy.pt").write_bytes(b"")
        (folder / "summary.json").write_text(json.dumps({"episodes": 300, "episodes_to_solve": None, "solved": False,
                                                         "wall_time": 60.0}))
        (folder / "metrics.csv").write_text("episode,length\n" + "".join(f"{k},500\n" for k in range(300)))


def fake_drive(driver, track, starts, record=False):
    if driver["kind"] == "driver":
        times = [12.0, 11.0]
    else:  # a kept policy: its laps on MuJoCo (its own world, where none is given); the bicycle worlds': off on lap 2
        episode = int(Path(driver["run"]).stem.removeprefix("episode-"))
        times = LAPS[episode] if driver.get("world", {"domain": "f1tenth"})["domain"] == "f1tenth" else [14.0]
    rows = [{"track": race_policies.track_name(track), "start": start, "lap_times": times,
             "ratios": [t / 10.0 for t in times], "floor": {"from_rest": 10.0, "flying": 10.0}} for start in starts]
    return {"rows": rows, "path": []}


@pytest.fixture
def selected(tmp_path, monkeypatch):
    fake_runs(tmp_path)
    monkeypatch.setattr(race_policies, "drive", fake_drive)
    return tmp_path, race_cross.select(tmp_path, BUDGET)


def test_each_run_keeps_the_checkpoint_with_the_most_train_track_laps_then_the_fastest(selected):
    out, selection = selected
    assert selection["tracks"] == list(TRAIN_TRACKS)
    assert [(r["world"], r["seed"]) for r in selection["runs"]] == [("mujoco", 0), ("mujoco", 1), ("ks", 0), ("ks", 1)]
    mujoco = selection["runs"][0]
    # 100 and 200 finish every lap of the 6 train tracks, 300 only half; 200's IQM 1.0 beats 100's 1.15
    assert mujoco["episode"] == 200 and mujoco["policy"] == "runs/race/race-mujoco/ppo-race/seed0/policies/episode-000200.pt"
    assert [(c["episode"], c["finished"], c["attempted"]) for c in mujoco["candidates"]] == [
        (100, 12, 12), (200, 12, 12), (300, 6, 12)]
    assert mujoco["candidates"][1]["iqm"] == pytest.approx(1.0)
    # all three tie on the bicycle world (lap 1 in 14 s, then off): the later episode is kept
    assert selection["runs"][2]["episode"] == 300
    assert race_policies.chosen_policy(out, mujoco) == str(out / mujoco["policy"])


def test_every_chosen_policy_drives_every_world_and_the_race_section_judges_the_chosen_one(selected, monkeypatch):
    out, selection = selected
    part = race_cross.section(out, BUDGET, selection)
    assert part["tracks"] == list(HELD_OUT_TRACKS[:3]) and part["starts"] == [0, 1]
    cells = {(c["trained"], c["evaluated"]): c for c in part["cells"]}
    assert set(cells) == {(a, b) for a in ("mujoco", "ks") for b in ("mujoco", "ks")}
    # 2 seeds × 3 tracks × 2 starts × RACE_LAPS laps a cell; the chosen policies: mujoco's (200) lap all on MuJoCo
    attempted = 2 * 3 * 2 * RACE_LAPS
    assert (cells[("mujoco", "mujoco")]["finished"], cells[("mujoco", "mujoco")]["attempted"]) == (attempted, attempted)
    assert cells[("mujoco", "ks")]["finished"] == attempted // 2 and cells[("ks", "mujoco")]["iqm"] == pytest.approx(1.02)
    fields = race_cross.finding(part)
    assert "| trained on | on MuJoCo | on KS |" in fields["table"]
    assert fields["verdict"].startswith(f"trained on MuJoCo: {attempted}/{attempted} laps on it, {attempted // 2}/")
    judged = race_policies.section(out, BUDGET, selection=selection)  # the MuJoCo seeds, each its chosen policy
    seeds = [p for p in judged["policies"] if p["kind"] == "ppo"]
    assert [(p["name"], p["chosen_episode"]) for p in seeds] == [("PPO seed 0", 200), ("PPO seed 1", 200)]


def test_the_fine_tuning_verdict_counts_the_criterion_and_the_held_out_laps_and_tests_them():
    part = {"rows": [{"start": "zero-shot", "seeds": 5, "cap": 300, "episodes_per_seed": [], "drives": 60,
                      "finished": 40, "finished_per_seed": [8] * 5, "lap_ratio": 1.6, "progress": 1.0},
                     {"start": "finetune", "chosen_episodes": [50, 50, 100, 50, 300], "window": 50,
                      "first_races": [13, 29, 11, 31, 32], "last_races": [3, 0, 4, 9, 14], "seeds": 5, "cap": 300,
                      "episodes_per_seed": [40, 60, 50, None, 45],
                      "drives": 60, "finished": 50, "finished_per_seed": [12, 10, 12, 4, 12], "lap_ratio": 1.6,
                      "progress": 1.0},
                     {"start": "scratch", "chosen_episodes": [300] * 5, "window": 50,
                      "first_races": [1, 6, 1, 0, 0], "last_races": [0, 1, 3, 2, 0], "seeds": 5, "cap": 300,
                      "episodes_per_seed": [None, 280, None, None, None],
                      "drives": 60, "finished": 9, "finished_per_seed": [0, 9, 0, 0, 0], "lap_ratio": 1.7,
                      "progress": 0.3}], "tracks": list(HELD_OUT_TRACKS), "failures": []}
    cross, fine_tuning = findings.race_cross_findings(None, part)
    assert cross is None
    assert fine_tuning.title == race_cross.FINETUNE_TITLE
    assert ("finetune: 4/5 met the laps criterion, 116/250 → 30/250 training races finished, 50/60 held-out laps"
            in fine_tuning.verdict)
    assert ("scratch: 1/5 met the laps criterion, 8/250 → 6/250 training races finished, 9/60 held-out laps"
            in fine_tuning.verdict)
    assert "; the sources before fine-tuning 40/60" in fine_tuning.verdict
    z, p = findings.solving_test(part["rows"][1], part["rows"][2])
    assert z < 0 and p < 0.05 and f"z = {z:+.2f}" in fine_tuning.verdict
    table = "\n".join(fine_tuning.table)
    assert ("| finetune | 5 | 4/5 (50 [40, > 300] of 300) | 13, 29, 11, 31, 32 / 3, 0, 4, 9, 14 of 50 |"
            " 50, 50, 100, 50, 300 | 50/60 [") in table
    assert "| zero-shot | 5 | – | – | – | 40/60 [" in table
    assert race_cross.finetune_finding({"rows": []}) is None and race_cross.finding(None) is None
