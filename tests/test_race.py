"""f1tenth/race: the generated tracks, the CSV reader, the task's reward, termination and laps, its Gymnasium id,
and the pure-pursuit baseline."""

import math

import gymnasium
import numpy as np
import pytest

import pgmj  # noqa: F401  (registers the ids)
from pgmj.drivers.centreline import CentrelinePurePursuit as PurePursuit
from pgmj.tasks import load
from pgmj.tasks.race import CURVATURE_LOOKAHEAD, HELD_OUT_TRACKS, RACE_TRACKS, TEST_TRACKS, TRAIN_TRACKS, race_track
from pgmj.tasks.track import RACE_HALF_WIDTH, RACE_RADII, Track, generated_centreline, peanut_centreline


def test_the_benchmark_names_at_least_8_tracks_split_train_and_test():
    assert len(RACE_TRACKS) >= 8
    assert set(TRAIN_TRACKS) | set(HELD_OUT_TRACKS) == set(RACE_TRACKS) and not set(TRAIN_TRACKS) & set(HELD_OUT_TRACKS)
    assert set(TEST_TRACKS) <= set(HELD_OUT_TRACKS)
    assert len(TEST_TRACKS) >= 3


@pytest.mark.parametrize("name", sorted(RACE_TRACKS))
def test_generated_tracks_are_closed_smooth_and_in_f1tenths_range(name):
    track = race_track(name)
    gap = np.hypot(*(track.points[0] - track.points[-1]))
    radius = 1 / np.abs(track.curvature).max()
    jump = np.abs(np.diff(track.curvature)).max()
    print(f"{name}: {track.length:.1f} m, tightest radius {radius:.2f} m, closing gap {gap:.3f} m,"
          f" largest curvature step {jump:.4f} 1/m")
    assert gap == pytest.approx(track.seg_length.mean(), rel=0.02)  # the line closes on itself, evenly spaced
    assert track.half_width == RACE_HALF_WIDTH
    assert RACE_RADII[0] - 0.05 <= radius <= 5.0  # a bend near the drawn radius (at most the drawn radius range's top)
    assert radius > track.half_width  # the inner edge never folds over
    assert jump < 0.05  # smooth: no corner in the centreline
    assert 40 < track.length < 90
    assert np.array_equal(generated_centreline(RACE_TRACKS[name]), track.points)  # the same seed, the same track


def test_lane_track_is_unchanged_by_the_widths():
    track = Track(peanut_centreline(), 0.4)
    assert np.all(track.widths == 0.4) and track.half_width == 0.4


def test_csv_round_trip_in_f1tenth_racetracks_format(tmp_path):
    track = race_track("birch")
    widths = np.stack((np.full(len(track.points), 0.9), np.linspace(1.0, 1.3, len(track.points))), axis=1)
    original = Track(track.points, 0.9, widths=widths)
    path = tmp_path / "birch.csv"
    path.write_text(original.csv_text())
    assert path.read_text().splitlines()[0] == "# x_m, y_m, w_tr_right_m, w_tr_left_m"
    again = Track.from_csv(path)
    assert np.array_equal(again.points, original.points) and np.array_equal(again.widths, original.widths)
    assert again.half_width == 0.9
    # a file that repeats its first row at the end, as some do, is the same closed line
    lines = path.read_text().splitlines()
    (tmp_path / "closed.csv").write_text("\n".join(lines + [lines[1]]) + "\n")
    assert np.array_equal(Track.from_csv(tmp_path / "closed.csv").points, original.points)
    (tmp_path / "bad.csv").write_text("# x_m, y_m, w_tr_right_m, w_tr_left_m\n1.0, 2.0, 0.5\n")
    with pytest.raises(ValueError, match="bad.csv:2: expected four numbers"):
        Track.from_csv(tmp_path / "bad.csv")
    env = load("f1tenth", "race", task_kwargs={"track": str(path), "random": 0})
    assert env.reset().observation["state"][6] == pytest.approx(1.0, abs=0.06)  # room to the left edge


def test_race_rewards_progress_and_ends_off_track_with_discount_0():
    env = load("f1tenth", "race", task_kwargs={"random": 0})
    timestep = env.reset()
    assert timestep.observation["state"].shape == (8 + len(CURVATURE_LOOKAHEAD),)
    total, steps = 0.0, 0
    while not timestep.last():
        timestep = env.step(np.array([2.0, 0.0]))  # straight on: the first bend takes it off
        total += timestep.reward
        steps += 1
    info = env.task.step_info()
    assert timestep.discount == 0.0 and info["off_track"] and info["laps"] == 0
    assert total == pytest.approx(info["progress"]) and 1.0 < total < 30.0
    with pytest.raises(ValueError, match="track must be"):
        load("f1tenth", "race", task_kwargs={"track": "monza"})
    with pytest.raises(ValueError, match="laps"):
        load("f1tenth", "race", task_kwargs={"laps": 0})


def test_pure_pursuit_at_2_mps_laps_with_the_lap_time_the_speed_gives():
    env = load("f1tenth", "race", task_kwargs={"random": 0, "laps": 1, "track": "cedar"})
    policy = PurePursuit(lookahead=1.0, c=0.5, speed_limit=2.0)
    timestep = env.reset()
    while not timestep.last():
        timestep = env.step(policy.act(timestep.observation))
    info = env.task.step_info()
    expected = env.task.track.length / 2.0  # at 2 m/s, plus the run-up from rest
    print(f"lap {info['lap_times'][0]:.2f} s on {env.task.track.length:.1f} m at 2 m/s")
    assert timestep.discount == 0.0 and info["laps"] == 1 and info["is_success"]  # finished: the race is over
    assert expected < info["lap_times"][0] < expected + 1.5
    assert info["time"] == pytest.approx(info["lap_times"][0], abs=0.021)  # the episode ends on the lap line


def test_gymnasium_id_reports_laps_in_info():
    env = gymnasium.make("pgmj/F1TenthRace-v0")
    observation, info = env.reset(seed=0)
    assert observation.shape == (16,) and info["laps"] == 0 and info["lap_times"] == []
    observation, reward, terminated, truncated, info = env.step(np.array([1.0, 0.0]))
    assert reward == pytest.approx(info["progress"]) and not terminated and math.isfinite(reward)
    env.close()


def test_lidar_rays_start_at_the_sensor_not_the_rear_axle():
    """f1tenth_gym PR #144: a scan cast from the car's reference point reads the walls LIDAR_MOUNT[0] too far.
    Facing a wall square on, across the track, the ray straight ahead reads half-width − mount offset."""
    from pgmj.tasks.race import LIDAR_MOUNT, LIDAR_RANGE

    env = load("f1tenth", "race", task_kwargs={"random": 0, "lidar": 9})
    timestep = env.reset()
    assert timestep.observation["lidar"].shape == (9,) and np.all(timestep.observation["lidar"] <= LIDAR_RANGE)
    track = env.task.track
    x, y, heading, _ = track.pose_at(10.0)
    for side, width in ((1, track.widths[200, 1]), (-1, track.widths[200, 0])):
        env.physics.place(x, y, heading + side * math.pi / 2, 0.0, 0.0)
        env.physics.forward()
        ahead = env.physics.lidar_ranges()[4]  # the middle of 9 rays over 270°
        print(f"facing the {'left' if side > 0 else 'right'} wall: {ahead:.4f} m")
        assert ahead == pytest.approx(width - LIDAR_MOUNT[0], abs=2e-3)
    with pytest.raises(ValueError, match="lidar needs the MuJoCo car"):
        load("bicycle", "race", task_kwargs={"lidar": 4})
    with pytest.raises(ValueError, match="lidar must be"):
        load("f1tenth", "race", task_kwargs={"lidar": -1})
