"""pgmj.study.race_ppo: the study trains pgmj's ppo:race on the train tracks and evaluates its greedy policy beside
the pure pursuit on the held-out ones; the centre of mass's lateral acceleration (the car check's measure) reads
v²/r on a circle, the peak a_y goal is bounded on both sides, and the study's table, finding and summary line
render from a section's dict."""

import math

import numpy as np
import pytest

from pgmj.scripted import PURE_PURSUIT_TUNED
from pgmj.study import race_ppo
from pgmj.checks.car_measure import SMOOTHING, lateral_acceleration
from pgmj.tasks.race import TEST_TRACKS


@pytest.mark.slow  # ~70 s on 2 shared cores: the run's greedy evaluation (20 episodes) and 8 held-out races
def test_the_section_trains_ppo_race_on_the_train_tracks_and_drives_every_test_track(tmp_path):
    budget = type("Budget", (), {"race_episodes": 3, "race_starts": 1})()
    section = race_ppo.section(tmp_path, budget)
    assert section["run"] == "race/ppo_race_s0" and section["episodes"] == 3 and section["steps"] > 0
    config = race_ppo.race_config(3)
    assert (config.agent, config.preset, config.criterion) == ("ppo", "race", "laps")
    assert config.task_kwargs == {"track": "train"} and config.env_wrapper is None  # a train track each episode
    assert section["tracks"] == list(TEST_TRACKS)
    for name in race_ppo.POLICIES:
        assert [row["track"] for row in section["rows"][name]] == list(TEST_TRACKS)
    ginkgo = next(row for row in section["rows"]["pure_pursuit"] if row["track"] == "ginkgo")
    assert ginkgo["laps"] == 2  # the tuned pure pursuit laps ginkgo (reports/full)
    again = race_ppo.section(tmp_path, budget)  # the run is resumed, finished: the same policy, the same laps
    assert again["rows"] == section["rows"] and again["steps"] == section["steps"]
    text = race_ppo.finding(section)
    assert "trained by the study on the train tracks (`race/ppo_race_s0`: 3 episodes" in text[2]


def test_lateral_acceleration_on_a_circle_is_v_squared_over_r():
    """`pgmj.checks.car_measure.lateral_acceleration` of CoM positions sampled at the race's 50 Hz, both ways round:
    ±v²/r away from the ends (where np.gradient is one-sided), so the race's |a_y| is the car check's."""
    speed, radius, dt = 4.0, 2.5, 0.02
    t = np.arange(200) * dt
    omega = speed / radius
    for sign in (1.0, -1.0):
        positions = radius * np.stack([np.sin(omega * t), sign * (1 - np.cos(omega * t))], axis=1)  # sign: left
        inner = lateral_acceleration(positions, dt)[20:-20]
        error = np.max(np.abs(sign * inner / (speed ** 2 / radius) - 1.0))
        print(f"a_y on a circle ({'left' if sign > 0 else 'right'}): {inner.mean():+.4f} m/s² against"
              f" ±v²/r = {speed ** 2 / radius:.4f} (max rel. error {error:.1e}, window {SMOOTHING} s)")
        assert error < 0.01  # central differences: 1 − (ωΔt)²/12 per gradient ≈ 0.9983


def test_the_pure_pursuits_peak_a_y_is_judged_on_both_sides_on_the_starts_that_stayed_on():
    rows = [row("ginkgo", 0, [10.0, 9.5], 7.0), row("ginkgo", 1, [10.0], 12.0), row("hazel", 0, [11.0], 9.0)]
    assert race_ppo.peak_ay(rows, "ginkgo", 10.0) == pytest.approx(0.7)  # the start that left the track is not judged
    assert race_ppo.peak_ay(rows, "hazel", 10.0) is None
    assert [race_ppo.peak_ay_met(p) for p in (None, 0.69, 0.7, 1.02, 1.03)] == [False, False, True, True, False]


def row(track, seed, lap_times, peak, laps=2):
    return {"track": track, "seed": seed, "laps": len(lap_times), "lap_times": lap_times, "off_track": len(lap_times) < laps,
            "progress": 1.0, "time": sum(lap_times), "peak_ay": peak, "ay_95": 0.8 * peak}


def fake_section():
    """Two tracks, two starts: PPO 8 s laps on both; the pure pursuit 10 s on one and off the other's second lap."""
    rows = {"ppo": [row(t, s, [8.0 + s, 7.5], 9.0) for t in ("ginkgo", "hazel") for s in (0, 1)],
            "pure_pursuit": [row("ginkgo", s, [10.0, 9.5], 7.0) for s in (0, 1)]
            + [row("hazel", s, [11.0], 6.0) for s in (0, 1)]}
    result = {"tracks": ["ginkgo", "hazel"], "seeds": 2, "pure_pursuit": PURE_PURSUIT_TUNED, "mu_g": 10.0, "rows": rows,
              "median_lap_times": {"ppo": [8.5, 7.5], "pure_pursuit": [10.5, math.inf]}}
    result["median_lap_times"] = {name: [m if math.isfinite(m) else None for m in medians]
                                  for name, medians in result["median_lap_times"].items()}
    return {"run": "race/ppo_race_s0", "agent": "ppo:race", "episodes": 900, "steps": 1_900_000, "wall_time": 580.0,
            "solved_at": 870, "train_laps": 1.0, **result}


def test_the_finding_tabulates_each_track_and_the_medians_against_the_goal():
    section = fake_section()
    for name in race_ppo.POLICIES:  # the medians the fake gives are those `median_lap` computes from its rows
        recomputed = [race_ppo.median_lap(section["rows"][name], lap) for lap in (0, 1)]
        assert [m if m is not None else math.inf for m in section["median_lap_times"][name]] == recomputed
    text = race_ppo.finding(section)
    print("\n".join(text))
    assert text[0] == "### The race PPO against the pure pursuit"
    assert "(`race/ppo_race_s0`: 900 episodes, 1,900,000 steps, 580 s; it met the laps criterion at episode 870)" \
        in text[2]
    assert "| ginkgo | — | 4/4 | 4/4 | 8.50 | 10.00 | 7.50 | 9.50 | 0.90 | 0.70 | 0.56 |" in text  # no floors given
    assert "| hazel | — | 4/4 | 2/4 | 8.50 | 11.00 | 7.50 | — | 0.90 | — | — |" in text  # no pure pursuit start stayed on
    assert "| median lap 1, from rest | 8.50 | 10.50 | met (ratio 0.810) |" in text
    assert "| median lap 2, flying | 7.50 | — | met (the pure pursuit's unfinished) |" in text
    summary = race_ppo.verdict(section)[0]
    print(summary)
    assert "lap 1 (from rest) 8.50 s against 10.50 s, met (ratio 0.810)" in summary
    assert "Laps finished: PPO 8/8; pure pursuit 6/8" in summary
    assert "peak a_y 0.70–0.70·μg on the tracks it stayed on (between 0.7 and 1.02·μg on 1 of 2 tracks)" in summary


def test_the_goal_words_and_an_absent_section():
    assert race_ppo.lap_goal(10.6, 10.0)[:2] == (pytest.approx(1.06), False)
    assert race_ppo.lap_goal(10.4, 10.0)[1] and race_ppo.lap_goal(None, None)[1:] == (False, "both unfinished: undecided")
    assert race_ppo.lap_goal(None, 10.0)[1:] == (False, "not met (PPO's unfinished)")
    assert race_ppo.finding(None) == [] and race_ppo.verdict({}) == []


def test_each_track_row_shows_its_floor_beside_the_laps():
    """With the section's floors ({track: {"from_rest", "flying"}}, `drivers.racing_line.track_floors`), each
    track's row gives them beside its laps."""
    section = fake_section()
    section["floors"] = {"ginkgo": {"from_rest": 7.45, "flying": 6.91}}
    text = race_ppo.finding(section)
    assert any(line.startswith("| ginkgo | 7.45 / 6.91 | 4/4 | 4/4 | 8.50 |") for line in text)
    assert any(line.startswith("| hazel | — | ") for line in text)
