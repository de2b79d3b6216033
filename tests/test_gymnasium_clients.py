"""pgmj's ids as Gymnasium's clients read them (SB3, CleanRL, Gymnasium's wrappers): the spec's episode length,
its override, a JSON spec, the frame rate, and a recorded video's length."""

import importlib.util
import json

import gymnasium
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec

import pgmj  # noqa: F401  (registers the ids)
from pgmj.tasks.gym_env import TaskEnv
from pgmj.tasks.gym_ids import GYM_IDS, VECTOR_IDS

NEVER_FALLS = {"theta_threshold": 1e9, "x_threshold": 1e9}


def _episode_length(env, action=1):
    env.reset(seed=0)
    steps = 0
    while True:
        _, _, terminated, truncated, _ = env.step(action)
        steps += 1
        if terminated or truncated:
            return steps, terminated, truncated


@pytest.mark.parametrize("gym_id", sorted(GYM_IDS))
def test_spec_and_env_give_the_ids_episode_length(gym_id):
    steps = GYM_IDS[gym_id][2]
    assert gymnasium.spec(gym_id).max_episode_steps == steps
    env = gymnasium.make(gym_id)
    assert env.spec.max_episode_steps == steps
    env.close()


@pytest.mark.parametrize("steps", [50, 500, 1000])
def test_max_episode_steps_override_sets_the_episode_length(steps):
    env = gymnasium.make("pgmj/CartPole-v1", max_episode_steps=steps, **NEVER_FALLS)
    assert env.spec.max_episode_steps == steps
    assert _episode_length(env) == (steps, False, True)


def test_the_registered_length_holds_without_an_override_and_a_fall_still_terminates():
    assert _episode_length(gymnasium.make("pgmj/CartPole-v1", **NEVER_FALLS)) == (500, False, True)
    length, terminated, truncated = _episode_length(gymnasium.make("pgmj/CartPole-v1"))
    assert length < 500 and terminated and not truncated


@pytest.mark.parametrize("gym_id", sorted(GYM_IDS))
def test_spec_to_json_round_trips_and_makes_the_env(gym_id):
    text = gymnasium.spec(gym_id).to_json()
    spec = EnvSpec.from_json(text)
    assert json.loads(text)["entry_point"] == "pgmj.tasks.gym_env:TaskEnv"
    assert spec.vector_entry_point == ("pgmj.tasks.vector:TaskVectorEnv" if gym_id in VECTOR_IDS else None)
    env = gymnasium.make(spec)
    env.reset(seed=0)
    env.close()


def test_render_fps_is_each_ids_own_control_rate_with_no_leak_between_ids():
    drive = gymnasium.make("pgmj/F1TenthDrive-v0")  # 100 Hz, made first: a class-level value would leak
    pole = gymnasium.make("pgmj/CartPole-v1")       # 50 Hz
    lane = gymnasium.make("pgmj/F1TenthLane-v0")    # 50 Hz
    print("render_fps:", drive.metadata["render_fps"], pole.metadata["render_fps"], lane.metadata["render_fps"])
    assert drive.metadata["render_fps"] == 1 / drive.unwrapped.dt == 100
    assert pole.metadata["render_fps"] == lane.metadata["render_fps"] == 50
    assert drive.metadata["render_fps"] == 100  # unchanged by the later ids
    assert TaskEnv.metadata["render_fps"] is None


def _frames_and_video(tmp_path, steps):
    """An episode of `steps` steps filmed through Gymnasium's RenderCollection (a frame at reset and one a step),
    written at the env's render_fps by pgmj's MP4 writer; returns (frames, fps, the MP4's frames and seconds)."""
    import imageio_ffmpeg

    from pgmj.video import AtomicVideoWriter

    env = gymnasium.wrappers.RenderCollection(gymnasium.make(
        "pgmj/CartPole-v1", max_episode_steps=steps, render_mode="rgb_array",
        render_kwargs={"height": 64, "width": 96}, **NEVER_FALLS))
    assert _episode_length(env) == (steps, False, True)
    frames = env.render()
    fps = env.metadata["render_fps"]
    path = tmp_path / "episode.mp4"
    with AtomicVideoWriter(path, fps) as writer:
        for frame in frames:
            writer.append(frame)
    env.close()
    return frames, fps, imageio_ffmpeg.count_frames_and_secs(str(path))


def test_a_filmed_episode_has_steps_plus_one_frames_and_lasts_its_simulated_time(tmp_path):
    steps = 25
    frames, fps, (video_frames, seconds) = _frames_and_video(tmp_path, steps)
    simulated = steps / fps  # steps of 1/render_fps = control_timestep seconds
    print(f"{len(frames)} frames for {steps} steps; MP4 {video_frames} frames, {seconds:.3f} s at {fps} fps; "
          f"simulated {simulated:.3f} s (+ the first frame's {1 / fps:.3f} s)")
    assert len(frames) == video_frames == steps + 1
    # the first frame shows t = 0 and the last t = steps·dt: (steps + 1) frames of dt each
    assert abs(seconds - (steps + 1) / fps) < 0.5 / fps


@pytest.mark.skipif(importlib.util.find_spec("moviepy") is None,
                    reason="Gymnasium's RecordVideo needs moviepy (pip install 'pgmj[video]')")
def test_record_video_writes_steps_plus_one_frames_lasting_the_simulated_time(tmp_path):
    import imageio_ffmpeg

    steps = 25
    env = gymnasium.wrappers.RecordVideo(gymnasium.make(
        "pgmj/CartPole-v1", max_episode_steps=steps, render_mode="rgb_array",
        render_kwargs={"height": 64, "width": 96}, **NEVER_FALLS), str(tmp_path), episode_trigger=lambda e: e == 0)
    assert _episode_length(env) == (steps, False, True)
    env.close()
    (path,) = tmp_path.glob("*.mp4")
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(path))
    fps = 1 / env.unwrapped.dt
    print(f"RecordVideo: {frames} frames, {seconds:.3f} s at {fps} fps for {steps} steps")
    assert frames == steps + 1 and abs(seconds - (steps + 1) / fps) < 0.5 / fps


def test_reset_seed_reseeds_the_tasks_start_state():
    env = gymnasium.make("pgmj/F1TenthLane-v0")
    first, _ = env.reset(seed=11)
    env.reset(seed=12)
    again, _ = env.reset(seed=11)
    np.testing.assert_array_equal(first, again)


@pytest.mark.skipif(importlib.util.find_spec("moviepy") is None,
                    reason="Gymnasium's RecordVideo needs moviepy (pip install 'pgmj[video]')")
def test_record_video_films_the_race_from_the_camera_that_follows_the_car(tmp_path):
    import imageio.v3 as iio
    import imageio_ffmpeg

    steps = 25
    env = gymnasium.wrappers.RecordVideo(gymnasium.make("pgmj/F1TenthRace-v0", max_episode_steps=steps,
                                                        render_mode="rgb_array"), str(tmp_path))
    env.reset(seed=0)
    for _ in range(steps):
        env.step(np.array([2.0, 0.0], dtype=np.float32))
    env.close()
    (path,) = tmp_path.glob("*.mp4")
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(path))
    last = iio.imread(path, index=frames - 1).astype(int)
    red = int((last[..., 0] - last[..., 1] > 60).sum())  # the body's red (255, 118, 103 lit); the floor is grey
    print(f"RecordVideo on the race: {frames} frames for {steps} steps, the car {red} red pixels of 320 x 240")
    assert frames == steps + 1 and red > 150


@pytest.mark.skipif(importlib.util.find_spec("stable_baselines3") is None, reason="needs stable-baselines3")
def test_sb3_takes_its_own_make_vec_env_of_the_race_and_refuses_gymnasiums_make_vec(tmp_path, monkeypatch):
    import tempfile

    from stable_baselines3 import PPO

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # SB3's logger makes an SB3-<time> folder there
    from stable_baselines3.common.env_util import make_vec_env

    envs = make_vec_env("pgmj/F1TenthRaceNormalized-v0", n_envs=2, seed=0, env_kwargs={"track": "ginkgo"})
    assert envs.reset().shape == (2, 16) and envs.action_space == gymnasium.spaces.Box(-1, 1, (2,), np.float32)
    PPO("MlpPolicy", envs, n_steps=32, batch_size=32, device="cpu").learn(64)
    with pytest.raises(ValueError, match="not a Gymnasium environment"):
        PPO("MlpPolicy", gymnasium.make_vec("pgmj/F1TenthRace-v0", num_envs=2), device="cpu")
