"""The race transfer: the view's mapping, a hand-made cart-pole policy driving a lap, the negative control, the table."""

import numpy as np
import pytest

from pgmj.drivers.centreline import PURE_PURSUIT_TUNED
from pgmj.drivers.centreline import CentrelinePurePursuit as PurePursuit
from pgmj.study import race_transfer
from pgmj.tasks.views import limits_scale
from pgmj.tasks import cartpole, f1tenth
from pgmj.tasks.track import RACE_HALF_WIDTH

GAIN = np.array((2.0, 0.6, 2.5, 0.3))  # pgmj.scripted.LaneKeeper's: push +x (steer right) when the state is positive


def pushes(state):
    """A continuous cart-pole policy: F = 10·(gain · state), clipped to ±10 N."""
    return np.array([np.clip(cartpole.GYM.force_mag * (GAIN @ state), -cartpole.GYM.force_mag, cartpole.GYM.force_mag)])


def test_the_view_reads_the_race_state_scaled_and_maps_the_action_to_steering_with_the_pure_pursuits_throttle():
    env = race_transfer.race_env("ginkgo", seed=0)
    view = race_transfer.race_view(env, "limits", continuous=True)
    timestep = view.reset()
    raw = env.task.get_observation(env.physics)["state"]
    factors = limits_scale(RACE_HALF_WIDTH, f1tenth.LANE_HEADING_LIMIT)
    assert factors[0] == pytest.approx(cartpole.GYM.x_threshold / RACE_HALF_WIDTH)
    np.testing.assert_array_equal(timestep.observation["state"], raw[:4] * factors)
    assert view.observation_spec()["state"].shape == (4,)
    throttle = PurePursuit(**PURE_PURSUIT_TUNED).act({"state": raw})[0]
    accel, steer = view.lane_action(np.array([cartpole.GYM.force_mag]))
    assert accel == throttle and steer == pytest.approx(-f1tenth.CAR.steer_max)  # push +x: full right
    with pytest.raises(ValueError):
        view.lane_action(np.array([np.nan]))
    discrete = race_transfer.race_view(race_transfer.race_env("ginkgo", seed=0), "identity", continuous=False)
    discrete.reset()
    assert [discrete.lane_action(a)[1] for a in (0, 1)] == list(f1tenth.LANE_STEER_BY_ACTION)


def test_a_cart_pole_state_feedback_laps_a_held_out_track_and_its_sign_flipped_view_leaves_at_once():
    kept = race_transfer.drive(pushes, "ginkgo", "identity", True, race_transfer.CONTROL_SEED)
    flipped = race_transfer.drive(pushes, "ginkgo", "flipped", True, race_transfer.CONTROL_SEED)
    print(kept, flipped)
    assert kept["finished"] and 10.0 < kept["lap_time"] < 15.0  # measured 11.97 s; the pure pursuit 11.63 s
    assert not flipped["finished"] and flipped["progress"] < 0.05  # measured 0.02 of the lap


def test_the_table_counts_only_solved_sources_and_gives_wilson_intervals():
    finished = {"finished": True, "progress": 1.0004, "lap_time": 12.0}
    off = {"finished": False, "progress": 0.25, "lap_time": None}
    tracks = ("ginkgo", "hazel")

    def result(solved, outcome):
        return {"solved": solved, "outcomes": {f"{s}@{t}": outcome for s in race_transfer.RACE_TRANSFER for t in tracks}}

    results = {("cartpole/balance", "ppo", 0): result(True, finished), ("cartpole/balance", "ppo", 1): result(True, off),
               ("cartpole/balance", "ppo", 2): result(False, finished)}
    floors = {"ginkgo": {"from_rest": 8.0, "flying": 7.5}, "hazel": {"from_rest": 10.0, "flying": 9.0}}
    rows = race_transfer.summarise(results, [("cartpole/balance", "ppo")], 3, tracks, floors)
    assert [r["scale"] for r in rows] == list(race_transfer.RACE_TRANSFER)
    row = rows[0]
    assert (row["seeds"], row["dropped"], row["drives"], row["finished"]) == (3, 1, 4, 2)
    assert row["progress"] == pytest.approx(0.625) and row["lap_time"] == 12.0  # progress capped at one lap
    assert row["lap_ratio"] == pytest.approx(np.median([12 / 8, 12 / 10]))
    references = [{"policy": name, "k": 0.1 if "k·" in name else None, "track": t, **off}
                  for name in race_transfer.REFERENCES for t in tracks]
    text = "\n".join(race_transfer.finding({"tracks": list(tracks), "rows": rows, "references": references,
                                             "floors": floors}))
    print(text)
    assert "| `ppo` from `cartpole/balance` | limits | 2 (1) | 2/4 [15%, 85%] | 0.62 | 12.00 | 1.35 |" in text
    assert "floor from rest" in text and "ginkgo 8.00 s, hazel 10.00 s" in text
    assert "k = 0.1 s (tuned on the train tracks)" in text and "| pure pursuit | — | — | 0/2" in text
    assert "| linear rule | — | — | 0/2" in text
    assert race_transfer.finding({}) == [] and race_transfer.verdict(None) == []
    summary = race_transfer.verdict({"tracks": list(tracks), "rows": rows, "references": references})[0]
    assert "limits 2/4 [15%, 85%]; identity 2/4" in summary and "flipped (negative control) 2/4" in summary
    assert "pure pursuit 0/2" in summary and "linear rule 0/2" in summary


def test_the_references_drive_the_linear_rule_alone_beside_the_pure_pursuit():
    assert race_transfer.REFERENCES[:2] == ("pure pursuit", "linear rule")
    lap = race_transfer.alone("linear rule", "ginkgo", race_transfer.CONTROL_SEED)
    print(lap)
    assert lap["finished"] and 10.0 < lap["lap_time"] < 15.0  # measured 12.7 s (1.70x the floor from rest)
