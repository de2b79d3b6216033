"""``pgmj video``: files, real-time fps, atomic writes, scripted policies, trained policies."""

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pytest

import pgmj  # noqa: F401
from pgmj import cli, scripted, tasks, video


def _pgmj(*argv):
    return cli.main([str(a) for a in argv])


def test_cartpole_video_is_h264_mp4_at_real_time_fps(tmp_path, capsys):
    out = tmp_path / "cartpole.mp4"
    assert _pgmj("video", "--task", "cartpole/balance", "--width", 96, "--height", 64, "--max-steps", 30,
                 "--out", out) == 0
    assert "31 frames" in capsys.readouterr().out
    with imageio.get_reader(out) as reader:
        meta = reader.get_meta_data()
        frames = [frame for frame in reader]
    assert meta["codec"] == "h264" and meta["fps"] == pytest.approx(50.0)  # 1 / 0.02 s
    assert len(frames) == 31 and frames[0].shape == (64, 96, 3)
    assert not list(tmp_path.glob(".*partial*"))


def test_car_gif_keeps_real_time_with_every_second_frame(tmp_path):
    out = tmp_path / "eight.gif"
    assert _pgmj("video", "--task", "f1tenth/drive", "--width", 96, "--height", 64, "--max-steps", 40,
                 "--out", out) == 0
    with imageio.get_reader(out) as reader:
        frames = [frame for frame in reader]
        duration = reader.get_meta_data().get("duration")
    assert len(frames) == 21  # 41 states at 100 Hz, every second one
    assert duration == pytest.approx(20, abs=1)  # ms a frame: 50 fps, real time


def test_fps_option_overrides_real_time(tmp_path):
    out = tmp_path / "slow.mp4"
    result = video.export_video("cartpole/balance", out, width=64, height=48, fps=10, max_steps=5, progress=False)
    assert result["fps"] == 10 and result["frames"] == 6
    with imageio.get_reader(out) as reader:
        assert reader.get_meta_data()["fps"] == pytest.approx(10.0)


def test_overlay_draws_text_and_can_be_left_out(tmp_path):
    env = tasks.load("cartpole", "balance", task_kwargs={"random": 0})
    episode = video.record_episode(env, "cartpole", scripted.CartPoleLQR(env.action_spec()), max_steps=3)
    renderer = video.StateRenderer(env.physics.model.ptr, 160, 120)
    try:
        with_text = renderer.frame(episode.qpos[3], "fixed", text=video._overlay_text(0, 1, 3, 3.0))
        without = renderer.frame(episode.qpos[3], "fixed")
    finally:
        renderer.close()
    corner = (slice(0, 30), slice(0, 60))
    assert with_text[corner].mean() > without[corner].mean() + 5


@pytest.mark.parametrize("argv, message", [
    (["--task", "cartpole/balance", "--out", "{tmp}/x.avi"], "must end in .mp4 or .gif"),
    (["--task", "cartpole/nope", "--out", "{tmp}/x.mp4"], "unknown task 'nope'"),
    (["--task", "cartpole/balance", "--width", "65", "--out", "{tmp}/x.mp4"], "even width and height"),
    (["--task", "cartpole/balance", "--camera", "nope", "--out", "{tmp}/x.mp4"], "no camera 'nope'"),
    (["--task", "cartpole/balance", "--out", "{tmp}/missing/x.mp4"], "does not exist"),
    (["--policy", "{tmp}/no_run", "--out", "{tmp}/x.mp4"], "neither 'scripted' nor an existing run"),
    (["--task", "cartpole/balance", "--fps", "0", "--out", "{tmp}/x.mp4"], "--fps must be a positive number"),
    (["--task", "cartpole/balance", "--max-steps", "0", "--out", "{tmp}/x.mp4"], "--max-steps must be at least 1"),
])
def test_bad_input_fails_with_one_sentence_and_no_file(tmp_path, capsys, argv, message):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert _pgmj("video", *argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not [p for p in tmp_path.rglob("*") if p.is_file()]


@pytest.mark.parametrize("kill", [signal.SIGKILL, signal.SIGTERM])
def test_a_killed_export_leaves_no_file_under_the_final_name(tmp_path, kill):
    out = tmp_path / "long.mp4"
    process = subprocess.Popen([sys.executable, "-m", "pgmj.cli", "video", "--task", "cartpole/balance",
                                "--width", "320", "--height", "240", "--episodes", "20", "--out", str(out)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.time() + 60
    while time.time() < deadline and not list(tmp_path.glob(".long.partial-*.mp4")):
        time.sleep(0.05)
    assert list(tmp_path.glob(".long.partial-*.mp4")), "the export never started writing"
    time.sleep(0.3)
    process.send_signal(kill)
    process.wait(timeout=30)
    assert not out.exists()
    if kill == signal.SIGTERM:  # a catchable signal also removes the temporary file
        assert not list(tmp_path.glob(".long.partial-*"))


def test_scripted_lqr_balances_the_full_episode_discrete_and_continuous():
    for task in ("balance", "balance_continuous"):
        env = tasks.load("cartpole", task, task_kwargs={"random": 3})
        episode = video.record_episode(env, "cartpole", scripted.CartPoleLQR(env.action_spec()))
        assert episode.returns[-1] == 500.0, task
        assert np.abs(episode.truth[:, 1]).max() < 0.1


def test_scripted_swingup_reaches_and_holds_the_top():
    env = tasks.load("cartpole", "swingup", task_kwargs={"random": 0})
    episode = video.record_episode(env, "cartpole", scripted.CartPoleSwingup(env.action_spec()))
    last_two_seconds = np.cos(episode.truth[-100:, 1])
    assert last_two_seconds.min() > np.cos(0.3)


def test_figure_eight_drives_left_then_right_within_the_kinematic_regime():
    from pgmj.checks.car import KINEMATIC_REGIME_AY
    env = tasks.load("f1tenth", "drive", task_kwargs={"tyre": "rigid"})  # open loop: the slip car understeers
    policy = scripted.FigureEight(env.action_spec(), control_timestep=env.control_timestep())
    assert policy.speed ** 2 / 1.5 <= KINEMATIC_REGIME_AY
    steps = round((policy.run_up + 2 * policy.circle_time) / env.control_timestep())
    episode = video.record_episode(env, "f1tenth", policy, max_steps=steps)
    heading = np.unwrap(episode.truth[:, 2])
    turn_left = heading[round((policy.run_up + policy.circle_time) / 0.01)] - heading[0]
    assert turn_left == pytest.approx(2 * np.pi, abs=0.3)
    assert heading[-1] - heading[0] == pytest.approx(0.0, abs=0.3)
    # back near the start after one eight
    assert np.hypot(*(episode.truth[-1, :2] - episode.truth[round(policy.run_up / 0.01), :2])) < 0.3


def test_lane_keeper_keeps_the_lane():
    for task in ("lane", "lane_continuous"):
        env = tasks.load("f1tenth", task, task_kwargs={"random": 0})
        episode = video.record_episode(env, "f1tenth", scripted.LaneKeeper(env.action_spec()))
        assert episode.returns[-1] == 500.0, task


@pytest.mark.parametrize("tyre, prediction, tolerance", [("rigid", "bicycle_prediction", 0.03),
                                                          ("slip", "single_track_prediction", 0.07)])
def test_reference_prediction_replays_the_recorded_inputs(tyre, prediction, tolerance):
    env = tasks.load("f1tenth", "drive", task_kwargs={"initial_speed": 1.5, "tyre": tyre})
    policy = scripted.FigureEight(env.action_spec(), run_up=0.0, control_timestep=0.01)
    episode = video.record_episode(env, "f1tenth", policy, max_steps=200)
    predicted = getattr(video, prediction)(episode, 0.01)
    assert predicted.shape == (201, 3)
    # measured 1.4 cm (rigid vs KS) and 3.5 cm (slip vs ST, whose small-angle yaw rate is 1.6 % low at φ = 0.22)
    error = np.hypot(*(predicted[-1, :2] - episode.truth[-1, :2]))
    print(f"{tyre}: {prediction} ends {100 * error:.2f} cm from the car after 3 m")
    assert error < tolerance


def test_policy_from_a_training_run(tmp_path, capsys):
    run = tmp_path / "run"
    assert _pgmj("train", "--task", "cartpole/balance_v0", "--agent", "actor-critic", "--episodes", 2,
                 "--out", run) == 0
    out = tmp_path / "trained.mp4"
    assert _pgmj("video", "--policy", run, "--width", 64, "--height", 48, "--max-steps", 10, "--out", out) == 0
    printed = capsys.readouterr().out
    frames = int(re.search(r"(\d+) frames", printed).group(1))
    steps = int(float(re.search(r"episode returns ([\d.]+)", printed).group(1)))  # +1 a step on the cart-pole
    assert out.is_file() and frames == min(10, steps) + 1, printed  # the start frame, then one a step
    assert _pgmj("video", "--policy", run, "--task", "cartpole/swingup", "--out", tmp_path / "x.mp4") == 2
    assert "was trained on 'cartpole/balance_v0'" in capsys.readouterr().err


@pytest.mark.slow
def test_default_exports_of_every_scripted_task(tmp_path):
    os.makedirs(tmp_path, exist_ok=True)
    for domain, task in tasks.ALL_TASKS:
        if (domain, task) in (("bicycle", "lane"), ("bicycle", "lane_continuous")):
            continue  # no scripted driver (tests/test_video_tasks.py films bicycle/race, the car posed at its state)
        out = tmp_path / f"{domain}_{task}.mp4"
        result = video.export_video(f"{domain}/{task}", out, width=320, height=240, progress=False)
        assert Path(result["path"]).stat().st_size > 10_000


def test_the_race_and_the_drive_give_their_actions_as_the_bicycle_inputs():
    """(a, φ) as the task applies it, for every f1tenth task the video exporter drives (the race's too)."""
    import numpy as np

    from pgmj.tasks import load
    from pgmj.video import car_inputs_of

    for task, action, expected in (("race", np.array([8.25, 0.0625]), (8.25, 0.0625)),
                                   ("drive", np.array([-1.5, 0.25]), (-1.5, 0.25)),
                                   ("lane_continuous", np.array([0.125]), (0.0, 0.125))):
        assert car_inputs_of(load("f1tenth", task).task, action) == expected, task
    lane = load("f1tenth", "lane").task
    assert car_inputs_of(lane, 0)[1] == -car_inputs_of(lane, 1)[1] != 0.0
