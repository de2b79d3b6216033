"""Filming the race and the reference worlds: a run's own task settings, --task-kwargs, the camera that follows
the car (the car's size in pixels, both edges in view, no dark speckles, no black beyond a map's floor), and the
bicycle worlds drawn as the MuJoCo car posed at their state."""

import json
import math
import subprocess
import sys

import gymnasium
import mujoco
import numpy as np
import pytest

import pgmj  # noqa: F401  (registers the ids)
from pgmj import cli, video
from pgmj.rendering import track_view
from pgmj.tasks.race import race_track
from pgmj.tasks.track import Track


def _pgmj(*argv):
    return cli.main([str(a) for a in argv])


@pytest.fixture(scope="module")
def race_run(tmp_path_factory):
    """A race run trained (one episode) on ginkgo with 8 LiDAR rays: 24 observation values, not 16."""
    run = tmp_path_factory.mktemp("race") / "run"
    assert _pgmj("train", "--task", "f1tenth/race", "--agent", "reinforce", "--episodes", 1, "--task-kwargs",
                 json.dumps({"track": "ginkgo", "lidar": 8, "time_limit": 2.0}), "--out", run) == 0
    return run


def test_a_race_run_is_filmed_on_its_own_track_with_its_lidar(race_run, tmp_path, capsys):
    heard = []
    _, _, env, policy = video.load_task_policy(None, str(race_run), seed=0, warn=heard.append)
    assert np.array_equal(env.task.track.points, race_track("ginkgo").points) and env.task.lidar == 8
    assert policy.observation_size == 24 and heard == []
    out = tmp_path / "race.mp4"
    assert _pgmj("video", "--policy", race_run, "--width", 160, "--height", 120, "--max-steps", 5,
                 "--out", out) == 0
    printed = capsys.readouterr()
    assert "6 frames" in printed.out and "warning" not in printed.err


def test_a_flag_that_overrides_the_run_warns_in_one_sentence(race_run, tmp_path, capsys):
    heard = []
    _, _, env, _ = video.load_task_policy(None, str(race_run), seed=0, task_kwargs={"track": "hazel"},
                                          warn=heard.append)
    assert np.array_equal(env.task.track.points, race_track("hazel").points) and env.task.lidar == 8
    (message,) = heard
    print(message)
    assert "track='hazel' (the run: 'ginkgo')" in message and message.count(". ") == 0
    out = tmp_path / "hazel.mp4"
    assert _pgmj("video", "--policy", race_run, "--task-kwargs", '{"track": "hazel", "tyre": "rigid"}',
                 "--width", 160, "--height", 120, "--max-steps", 2, "--out", out) == 0
    warnings = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
    assert len(warnings) == 1 and "tyre='rigid' (the run: the task's default)" in warnings[0], warnings


def test_a_scripted_driver_takes_task_kwargs_and_bad_ones_are_one_sentence(tmp_path, capsys):
    _, _, env, _ = video.load_task_policy("f1tenth/race", "scripted", seed=0, task_kwargs={"track": "ivy"})
    assert np.array_equal(env.task.track.points, race_track("ivy").points)
    assert _pgmj("video", "--task", "f1tenth/race", "--task-kwargs", '{"track": "nowhere"}',
                 "--out", tmp_path / "x.mp4") == 2
    with pytest.raises(SystemExit) as exit_status:  # argparse's own refusal of the flag
        _pgmj("video", "--task", "f1tenth/race", "--task-kwargs", "[1]", "--out", tmp_path / "x.mp4")
    assert exit_status.value.code == 2
    err = capsys.readouterr().err
    assert "track must be one of" in err and "must be a JSON object" in err and "Traceback" not in err
    assert not (tmp_path / "x.mp4").exists()


def _segmentation(env) -> np.ndarray:
    physics = env.unwrapped.physics
    scene = physics.posed() if hasattr(physics, "posed") else physics
    camera = track_view.default_camera(scene.model.ptr)
    return physics.render(240, 320, camera_id=camera, segmentation=True)[..., 0], scene.model.ptr


def _geom_pixels(segmentation, model, name) -> int:
    return int((segmentation == mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)).sum())


@pytest.mark.parametrize("gym_id", ["pgmj/F1TenthRace-v0", "pgmj/BicycleRace-v0"])
def test_the_race_renders_from_a_camera_that_follows_the_car_with_both_edges_in_view(gym_id):
    env = gymnasium.make(gym_id, render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(60):  # 1.2 s at 2 m/s²
        env.step(np.array([2.0, 0.0]))
    frame = env.render()
    assert frame.shape == (240, 320, 3)
    segmentation, model = _segmentation(env)
    body = _geom_pixels(segmentation, model, "body")
    edge = segmentation == mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "track_edge")
    rows, columns = np.nonzero(segmentation == mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "body"))
    left, right = edge[:, :int(columns.min())].sum(), edge[:, int(columns.max()) + 1:].sum()
    print(f"{gym_id}: the car's body {body} px of 320 x 240 (centre at column {columns.mean():.0f}, row "
          f"{rows.mean():.0f}); track edge {left} px left of it, {right} px right")
    assert body > 200  # before: 2 px from the free camera
    assert left > 20 and right > 20
    assert 0.3 < columns.mean() / 320 < 0.7 and 0.4 < rows.mean() / 240 < 0.85


def test_the_race_floor_has_no_dark_speckles_from_either_camera():
    env = gymnasium.make("pgmj/F1TenthRace-v0", render_mode="rgb_array")
    env.reset(seed=0)
    physics = env.unwrapped.physics
    model = physics.model.ptr
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    assert not model.light_castshadow.any()
    for camera in (-1, track_view.FOLLOW_CAMERA):
        rgb = physics.render(240, 320, camera_id=camera).astype(float)
        on_floor = physics.render(240, 320, camera_id=camera, segmentation=True)[..., 0] == floor
        dark = int((on_floor & (rgb.mean(axis=2) < 45)).sum())
        print(f"camera {camera}: {dark} dark floor pixels of {int(on_floor.sum())}")
        assert dark == 0  # before: 86 along the paint from the free camera (its shadow map's aliasing)


def test_a_map_beyond_the_models_floor_shows_floor_not_black(tmp_path):
    alder = race_track("alder")
    far = Track(alder.points * 2 + np.array([70.0, -40.0]), 1.0)  # reaches x = 94 m, past the 60 m floor
    path = tmp_path / "far.csv"
    path.write_text(far.csv_text())
    env = gymnasium.make("pgmj/F1TenthRace-v0", render_mode="rgb_array", track=str(path))
    env.reset(seed=0)
    segmentation, model = _segmentation(env)
    background = int((segmentation == -1).sum())
    print(f"start at {far.points[0].round(1).tolist()} m: {background} background pixels of 320 x 240")
    assert background == 0  # before: the floor ended at 60 m, the bottom third black


@pytest.mark.parametrize("gym_id", ["pgmj/BicycleRace-v0", "pgmj/BicycleLane-v0", "pgmj/BicycleLaneContinuous-v0"])
def test_a_reference_world_renders_the_mujoco_car_posed_at_its_state(gym_id):
    env = gymnasium.make(gym_id, render_mode="rgb_array")
    assert env.metadata["render_modes"] == ["rgb_array", "depth_array"]
    env.reset(seed=3)
    env.action_space.seed(3)  # the same actions every run
    for _ in range(40):
        env.step(env.action_space.sample() if gym_id.endswith("Lane-v0") else np.full(env.action_space.shape, 0.1))
    frame = env.render()
    physics = env.unwrapped.physics
    posed, pose = physics.posed().rear_axle_pose(), physics.rear_axle_pose()
    np.testing.assert_allclose(posed[:2], pose[:2], atol=1e-9)
    # the headings as angles: the posed car's quaternion gives (−π, π], the model's state may have wound past it
    assert abs(math.remainder(posed[2] - pose[2], 2 * math.pi)) < 1e-9, (posed[2], pose[2])
    segmentation, model = _segmentation(env)
    print(f"{gym_id}: the posed car's body {_geom_pixels(segmentation, model, 'body')} px")
    assert frame.shape == (240, 320, 3) and frame.std() > 5 and _geom_pixels(segmentation, model, "body") > 200
    depth = gymnasium.make(gym_id, render_mode="depth_array")
    depth.reset(seed=0)
    assert depth.render().shape == (240, 320)


def test_pgmj_video_films_a_reference_world_or_says_why_not_in_one_sentence(tmp_path):
    out = tmp_path / "bicycle_race.mp4"
    result = video.export_video("bicycle/race", out, width=160, height=120, max_steps=10, progress=False)
    assert out.is_file() and result["frames"] == 11
    run = subprocess.run([sys.executable, "-m", "pgmj.cli", "video", "--task", "bicycle/lane", "--out",
                          str(tmp_path / "lane.mp4")], capture_output=True, text=True, timeout=300)
    assert run.returncode == 2 and "Traceback" not in run.stderr and len(run.stderr.strip().splitlines()) == 1
    print(run.stderr.strip())
