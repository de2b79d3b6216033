"""The race's rules: the whole car inside the track, finishing told apart from a timeout, train tracks drawn at
reset, the time limit the laps need, and the tracks refused or warned about."""

import math
import warnings

import numpy as np
import pytest

from pgmj.tasks import load
from pgmj.tasks.race import FOOTPRINT, RACE_TIME_LIMIT, TRAIN_TRACKS, off_track_corner, race_track, time_limit_for
from pgmj.tasks.track import FULL_LOCK_RADIUS, Track


def test_a_car_with_its_rear_axle_inside_but_its_side_over_the_edge_is_off_the_track():
    track = race_track("cedar")
    x, y, heading, _ = track.pose_at(5.0)
    normal = np.array((-math.sin(heading), math.cos(heading)))
    left = track.widths[track.nearest((x, y))][1]
    half = FOOTPRINT["front left"][1]
    for e_y, expected in ((left - half - 0.03, None), (left - half + 0.03, "left"), (0.0, None)):
        px, py = np.array((x, y)) + e_y * normal
        corner = off_track_corner(track, px, py, heading)
        print(f"rear axle at e_y = {e_y:.3f} m of {left:.2f}: {corner}")
        assert (corner is None) == (expected is None) and (expected is None or corner[1] == expected)


def test_the_race_ends_when_a_corner_leaves_the_track_and_says_where():
    env = load("f1tenth", "race", task_kwargs={"track": "cedar", "random": 0, "start_range": 0.0})
    env.reset()
    track = env.task.track
    x, y, heading, _ = track.pose_at(3.0)
    e_y = track.half_width - 0.1  # the rear axle 0.1 m inside: the side, 0.155 m out, is over the edge
    env.physics.place(x - e_y * math.sin(heading), y + e_y * math.cos(heading), heading, 1.0, 0.0)
    timestep = env.step(np.zeros(2))
    info = env.task.step_info()
    print(env.task.left_track)
    assert timestep.last() and timestep.discount == 0.0 and info["off_track"] and not info["is_success"]
    assert info["left_edge"] == "left" and info["left_corner"].endswith("left") and 2.5 < info["left_arc"] < 4.0
    assert env.task.left_track["arc"] == info["left_arc"] and env.task.left_track["time"] > 0


def test_finishing_is_success_and_a_timeout_is_not():
    import gymnasium

    import pgmj  # noqa: F401  (the ids)

    env = gymnasium.make("pgmj/F1TenthRace-v0", track="cedar", max_episode_steps=5)
    env.reset(seed=0)
    for _ in range(5):
        _, _, terminated, truncated, info = env.step(np.array([1.0, 0.0]))
    assert truncated and not terminated and info["is_success"] is False and not info["off_track"]


def test_track_train_draws_every_train_track_at_reset():
    env = load("f1tenth", "race", task_kwargs={"track": "train", "random": 1})
    seen = set()
    for _ in range(30):
        env.reset()
        seen.add(round(env.task.track.length, 3))
    expected = {round(race_track(name).length, 3) for name in TRAIN_TRACKS}
    print(f"{len(seen)} of {len(expected)} train tracks drawn")
    assert seen == expected
    with pytest.raises(ValueError, match="lidar needs one track"):
        load("f1tenth", "race", task_kwargs={"track": "train", "lidar": 4})


def test_time_limit_follows_the_track_length_and_the_laps():
    short = load("f1tenth", "race", task_kwargs={"track": "cedar", "laps": 1})
    assert short.step_limit * short.control_timestep() == pytest.approx(RACE_TIME_LIMIT)
    t = np.linspace(0.0, 2 * math.pi, 4000, endpoint=False)
    big = Track(np.stack((60 * np.cos(t), 30 * np.sin(t)), axis=1), 1.1)
    assert time_limit_for(big, 3) == pytest.approx(3 * big.length / 2.0)
    env = load("f1tenth", "race", task_kwargs={"track": big, "laps": 3})
    print(f"a {big.length:.0f} m track, 3 laps: {env.step_limit * env.control_timestep():.0f} s")
    assert env.step_limit * env.control_timestep() == pytest.approx(3 * big.length / 2.0, abs=0.03)


def test_a_self_intersecting_track_is_refused_in_one_sentence():
    t = np.linspace(0.0, 2 * math.pi, 800, endpoint=False)
    eight = np.stack((10 * np.sin(t), 10 * np.sin(t) * np.cos(t)), axis=1)  # a figure of eight
    with pytest.raises(ValueError, match=r"^the track's centreline crosses itself \(near .*\)$"):
        Track(eight, 1.0)


def stadium(gap, straight=40.0, samples=400):
    """Two straights `gap` m apart joined by half circles (clockwise)."""
    r, half = gap / 2, straight / 2
    arc = np.linspace(math.pi / 2, -math.pi / 2, 40, endpoint=False)
    return np.vstack((np.stack((np.linspace(-half, half, samples, endpoint=False), np.full(samples, r)), axis=1),
                      np.stack((half + r * np.cos(arc), r * np.sin(arc)), axis=1),
                      np.stack((np.linspace(half, -half, samples, endpoint=False), np.full(samples, -r)), axis=1),
                      np.stack((-half - r * np.cos(arc), -r * np.sin(arc)), axis=1)))


def test_a_track_whose_edges_overlap_is_refused_in_one_sentence():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # its hairpins are tighter than full lock too
        with pytest.raises(ValueError, match=r"^the track's edges overlap: .* apart, less than their widths \(.*\)$"):
            Track(stadium(1.5), 1.1)  # two straights 1.5 m apart, each 1.1 m wide on either side
    Track(stadium(6.0), 1.1)  # 6 m apart: room between them


def test_a_map_tighter_than_full_lock_is_warned_about_in_one_sentence():
    t = np.linspace(0.0, 2 * math.pi, 400, endpoint=False)
    radius = 0.6
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        Track(np.stack((radius * np.cos(t), radius * np.sin(t)), axis=1), 0.2)
    messages = [str(w.message) for w in caught]
    print(messages)
    assert len(messages) == 1 and f"full-lock radius of {FULL_LOCK_RADIUS:.2f} m" in messages[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        race_track("cedar")  # the benchmark tracks bend no tighter than 1.2 m
