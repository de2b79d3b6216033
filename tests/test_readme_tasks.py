"""The README's task table is `pgmj.tasks.all_tasks()` with each task's Gymnasium id; its race section names
what the race gives (every info key, the track arguments, the time limit); its SB3 + RecordVideo example runs."""

import importlib.util
import pathlib
import re

import gymnasium
import pytest

import pgmj  # noqa: F401  (registers the ids)
from pgmj.tasks import all_tasks
from pgmj.tasks.gym_ids import GYM_IDS, NORMALIZED_IDS
from pgmj.tasks.race import RACE_TIME_LIMIT, TEST_TRACKS, TRAIN_TRACKS

README = (pathlib.Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")


def _section(title: str) -> str:
    match = re.search(rf"^(#+) {re.escape(title)}\n(.*?)(?=^#{{1,%d}} )" % 3, README, re.S | re.M)
    assert match, f"the README has no section {title!r}"
    return match.group(2)


def _task_table() -> dict:
    rows = {}
    for line in _section("The tasks").splitlines():
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        match = re.fullmatch(r"`(\w+/\w+)`", cells[0]) if line.startswith("|") else None
        if match:
            rows[match.group(1)] = cells
    return rows


def test_the_task_table_is_every_task_with_its_gymnasium_id_action_observation_and_purpose():
    rows = _task_table()
    tasks = [f"{domain}/{task}" for domain, task in all_tasks()]
    print(f"{len(rows)} rows; all_tasks(): {len(tasks)}")
    assert sorted(rows) == sorted(tasks)
    ids = {f"{domain}/{task}": gym_id for gym_id, (domain, task, *_) in GYM_IDS.items()}
    for task, (_, gym_id, action, observation, episode, purpose) in rows.items():
        assert gym_id == f"`{ids[task]}`", task
        assert action and observation and episode and len(purpose) > 20, task


def test_the_readme_names_pgmj_tasks_the_normalized_ids_and_the_sb3_and_cleanrl_entry_points():
    for text in ("`pgmj tasks`", "make_vec_env", "gymnasium.make_vec", "RecordVideo", "scripts/cleanrl_ppo.py",
                 *NORMALIZED_IDS):
        assert text in README, text


def test_the_race_section_names_every_info_key_the_race_gives_and_its_arguments():
    race = _section("The race")
    env = gymnasium.make("pgmj/F1TenthRace-v0")
    _, info = env.reset(seed=0)
    *_, step_info = env.step(env.action_space.sample())
    keys = sorted(set(info) | set(step_info))
    print("the race's info keys:", keys)
    for key in keys:
        assert f"`{key}`" in race, key
    for text in ("`track=`", "`lidar=N`", "`laps=`", "CSV", "`x_m, y_m, w_tr_right_m,", 'a Dict `{"state", "lidar"}`',
                 f"{RACE_TIME_LIMIT:g} s", f"max_episode_steps=3000", *(f"`{name}`" for name in TRAIN_TRACKS + TEST_TRACKS)):
        assert text in race, text
    assert gymnasium.spec("pgmj/F1TenthRace-v0").max_episode_steps == 3000
    with_lidar = gymnasium.make("pgmj/F1TenthRace-v0", lidar=4).observation_space
    assert isinstance(with_lidar, gymnasium.spaces.Dict) and sorted(with_lidar) == ["lidar", "state"]


@pytest.mark.skipif(importlib.util.find_spec("stable_baselines3") is None or importlib.util.find_spec("moviepy") is None,
                    reason="the example needs stable-baselines3 and moviepy (pip install 'pgmj[video]')")
def test_the_race_sections_sb3_and_record_video_example_runs(tmp_path, monkeypatch):
    (code,) = [block for block in re.findall(r"```python\n(.*?)```", _section("The race"), re.S)
               if "make_vec_env" in block]
    code = code.replace("total_timesteps=200_000", "total_timesteps=64").replace("n_envs=4", "n_envs=1")
    code = code.replace('PPO("MlpPolicy", envs, device="cpu")', 'PPO("MlpPolicy", envs, n_steps=64, batch_size=64, device="cpu")')
    code = code.replace('track="ginkgo")', 'track="ginkgo", max_episode_steps=40)')
    assert "n_steps=64" in code and "max_episode_steps=40" in code
    monkeypatch.chdir(tmp_path)
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # SB3's logger makes an SB3-<time> folder there
    exec(compile(code, "README.md", "exec"), {})
    (video,) = (tmp_path / "videos" / "race").glob("*.mp4")
    import imageio_ffmpeg

    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(video))
    print(f"{video.name}: {frames} frames")
    assert 2 <= frames <= 41
