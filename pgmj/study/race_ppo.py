"""The race PPO against the tuned pure pursuit on the held-out tracks (issues 22 and 30).

The study trains pgmj's own PPO (`pgmj.agents.ppo`, preset ``ppo:race``: CleanRL's ppo_continuous_action.py
as Config fields) on the race's `TRAIN_TRACKS`, exactly as

    pgmj train --task f1tenth/race --agent ppo:race --seed 0 --episodes N --until-solved --out OUT/race/ppo_race_s0

does (a train track drawn at each episode's start, the task's ``track="train"``; the "laps" criterion; `N` the
budget's `race_episodes`), resumable like every run. `evaluate_race` then drives its greedy policy (the
Gaussian's mean, on the observation normalised by the run's own statistics) and the tuned pure pursuit
(`pgmj.scripted.PURE_PURSUIT_TUNED`) from the same starts (reset seeds 0, 1, ...) on every test track, two laps
each (`pgmj.tasks.race.RACE_LAPS`: lap 1 from rest, lap 2 flying), and measures each episode's lateral
acceleration a_y as `pgmj validate car` does (`pgmj.checks.car_measure.lateral_acceleration` of the centre of
mass, over its 0.2 s window). Declared before the evaluation:

| goal                                                    | judged by                                         |
|---------------------------------------------------------|---------------------------------------------------|
| PPO's median lap time within 5% of the pure pursuit's, or better (`LAP_TIME_GOAL`) | the medians over (track, start) of lap 1 and of lap 2, an unfinished lap the slowest |
| the pure pursuit's peak a_y between 0.7·μ·g (`PEAK_AY_GOAL`) and the friction ceiling (`pgmj.reference.limit.FRICTION_CEILING`, 1.02·μ·g) | per test track, the highest over its starts that stayed on the track (a start that left it is judged on nothing: its slide is no cornering) |
"""

import math
from pathlib import Path

import numpy as np
import torch

from pgmj.reference.limit import FRICTION_CEILING
from pgmj.tasks.race import RACE_LAPS

RACE_ID = "pgmj/F1TenthRace-v0"
RACE_TASK, RACE_AGENT, RACE_SEED = "f1tenth/race", "ppo:race", 0
LAP_TIME_GOAL = 1.05  # PPO's median lap time at most 5% above the pure pursuit's (issue 22)
PEAK_AY_GOAL = 0.7  # the pure pursuit's peak a_y, in μg (issue 22)
POLICIES = {"ppo": "PPO", "pure_pursuit": "pure pursuit"}


def race_config(episodes: int):
    """The study's race run: `pgmj train`'s on a race (its train tracks, the laps criterion), until it laps."""
    from pgmj.training.config import TrainConfig
    from pgmj.training.train_command import race_defaults

    return TrainConfig(**race_defaults({"task": RACE_TASK, "agent": RACE_AGENT, "seed": RACE_SEED,
                                        "episodes": episodes, "until_solved": True}))


def train_race(out: Path, episodes: int):
    """(the trained policy, the run's summary, its folder): trained, or resumed, in ``out/race``."""
    from pgmj.training.loop import train
    from pgmj.training.policy_io import load_policy

    folder = Path(out) / "race" / f"ppo_race_s{RACE_SEED}"
    summary = train(race_config(episodes), folder, extend=True)
    return load_policy(folder), summary, folder


def drive_laps(env_id, track, seed, act) -> dict:
    """One episode on `track` from reset seed `seed`, `act` mapping each observation to the env's action: its laps,
    lap times (s; the first from rest), whether it left the track, its progress (m), time (s), and the peak and the
    95th percentile of its |a_y| (m/s²)."""
    import gymnasium

    from pgmj.checks.car_measure import centre_of_mass_xy, lateral_acceleration

    env = gymnasium.make(env_id, track=track)
    observation, info = env.reset(seed=seed)
    physics = env.unwrapped.physics
    positions = [centre_of_mass_xy(physics)]
    done = False
    while not done:
        observation, _, terminated, truncated, info = env.step(act(observation, env.action_space))
        positions.append(centre_of_mass_xy(physics))
        done = terminated or truncated
    lateral = np.abs(lateral_acceleration(np.array(positions), env.unwrapped.dt))
    env.close()
    return {"track": track, "seed": seed, "laps": int(info["laps"]), "lap_times": [float(t) for t in info["lap_times"]],
            "off_track": bool(info["off_track"]), "progress": float(info["progress"]), "time": float(info["time"]),
            "peak_ay": float(lateral.max()), "ay_95": float(np.percentile(lateral, 95))}


def median_lap(rows, lap) -> float:
    """The median over `rows` of lap `lap`'s time (s), a lap not finished counting as infinitely slow."""
    return float(np.median([row["lap_times"][lap] if len(row["lap_times"]) > lap else math.inf for row in rows]))


def evaluate_race(policy, env_id=RACE_ID, seeds=1) -> dict:
    """A pgmj policy's greedy action (`pgmj.training.policy_io.Policy`) and the tuned pure pursuit, each driven on
    every test track from each seed; the medians of each lap (None: unfinished, as JSON has no infinity)."""
    from pgmj.reference.bicycle import G
    from pgmj.drivers.centreline import PURE_PURSUIT_TUNED
    from pgmj.drivers.centreline import CentrelinePurePursuit as PurePursuit
    from pgmj.drivers.racing_line import track_floors
    from pgmj.tasks.race import CAR, TEST_TRACKS

    pursuit = PurePursuit(**PURE_PURSUIT_TUNED)
    policies = {"ppo": lambda obs, space: policy.act(obs, greedy=True),
                "pure_pursuit": lambda obs, space: pursuit.act({"state": obs})}
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # 64-wide layers: torch's intra-op threads only cost here
    try:
        rows = {name: [drive_laps(env_id, track, seed, act) for track in TEST_TRACKS for seed in range(seeds)]
                for name, act in policies.items()}
    finally:
        torch.set_num_threads(threads)
    finite = lambda x: x if math.isfinite(x) else None  # noqa: E731
    return {"tracks": list(TEST_TRACKS), "seeds": seeds, "pure_pursuit": PURE_PURSUIT_TUNED, "mu_g": CAR.mu * G,
            "rows": rows, "median_lap_times": {name: [finite(median_lap(rows[name], lap)) for lap in (0, 1)]
                                               for name in rows},
            "floors": track_floors(TEST_TRACKS)}  # each track's lap-time floor, beside the laps


def lap_goal(ppo, pursuit) -> tuple:
    """(ratio PPO / pure pursuit or None, goal met, the words): medians in s, None for unfinished."""
    if ppo is None and pursuit is None:
        return None, False, "both unfinished: undecided"
    if pursuit is None:
        return None, True, "met (the pure pursuit's unfinished)"
    if ppo is None:
        return None, False, "not met (PPO's unfinished)"
    ratio = ppo / pursuit
    return ratio, ratio <= LAP_TIME_GOAL, f"{'met' if ratio <= LAP_TIME_GOAL else 'not met'} (ratio {ratio:.3f})"


def _seconds(value) -> str:
    return "—" if value is None or not math.isfinite(value) else f"{value:.2f}"


def peak_ay(rows, track, mu_g, key="peak_ay") -> float | None:
    """A track's peak a_y over its starts that stayed on the track (or, with ``key="ay_95"``, the largest 95th
    percentile), in μg; None where every start left it."""
    kept = [row[key] for row in rows if row["track"] == track and not row["off_track"]]
    return max(kept) / mu_g if kept else None


def peak_ay_met(peak) -> bool:
    """The pure pursuit's goal: PEAK_AY_GOAL ≤ peak ≤ the friction ceiling (a peak above it is a measure or a
    contact gone wrong, not cornering)."""
    return peak is not None and PEAK_AY_GOAL <= peak <= FRICTION_CEILING


def _mu_g(value) -> str:
    return "—" if value is None else f"{value:.2f}"


def table(result) -> list[str]:
    """The per-track table (laps finished over the starts; lap times the medians over them, — unfinished) and the
    medians against the goal, as Markdown lines."""
    rows, mu_g = result["rows"], result["mu_g"]
    floors = result.get("floors") or {}  # sections made before the floor have none
    lines = ["| track | floor from rest / flying (s) | laps PPO | laps pure pursuit | lap 1 PPO (s) |"
             " lap 1 pure pursuit (s) | lap 2 PPO (s) | lap 2 pure pursuit (s) | peak a_y PPO / μg |"
             " peak a_y pure pursuit / μg | 95th pct a_y pure pursuit / μg |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for track in result["tracks"]:
        mine = {name: [row for row in rows[name] if row["track"] == track] for name in POLICIES}
        laps = [f"{sum(r['laps'] for r in mine[name])}/{RACE_LAPS * len(mine[name])}" for name in POLICIES]
        times = [_seconds(median_lap(mine[name], lap)) for lap in (0, 1) for name in POLICIES]
        peaks = [_mu_g(peak_ay(rows[name], track, mu_g)) for name in POLICIES]
        peaks.append(_mu_g(peak_ay(rows['pure_pursuit'], track, mu_g, 'ay_95')))
        floor = (f"{floors[track]['from_rest']:.2f} / {floors[track]['flying']:.2f}" if track in floors else "—")
        lines.append(f"| {track} | {floor} | " + " | ".join(laps + times + peaks) + " |")
    lines += ["", "| median over tracks × starts | PPO (s) | pure pursuit (s) | within 5% or better |", "|---|---|---|---|"]
    for lap, label in ((0, "lap 1, from rest"), (1, "lap 2, flying")):
        ppo, pursuit = (result["median_lap_times"][name][lap] for name in POLICIES)
        lines.append(f"| median {label} | {_seconds(ppo)} | {_seconds(pursuit)} | {lap_goal(ppo, pursuit)[2]} |")
    return lines


def section(out: Path, budget) -> dict:
    """The study's race PPO: trained for up to `budget.race_episodes` episodes on the train tracks (`train_race`),
    then it and the pure pursuit from `budget.race_starts` starts on each test track."""
    from pgmj.training.run_files import read_metrics

    policy, summary, folder = train_race(out, budget.race_episodes)
    steps = int(read_metrics(folder, "length").sum())
    return {"run": folder.relative_to(out).as_posix(), "agent": RACE_AGENT, "episodes": summary["episodes"],
            "steps": steps, "wall_time": summary["wall_time"], "solved_at": summary["episodes_to_solve"],
            "train_laps": float(read_metrics(folder, "finished")[-20:].mean()),
            **evaluate_race(policy, RACE_ID, budget.race_starts)}


TITLE = "The race PPO against the pure pursuit"


def finding(section) -> list[str]:
    """The report's paragraph and table for `section` (`section`'s dict)."""
    if not section:
        return []
    pursuit = ", ".join(f"{k} = {v:g}" for k, v in section["pure_pursuit"].items())
    return [f"### {TITLE}", "",
            f"pgmj's PPO (`{section['agent']}`, CleanRL's ppo_continuous_action.py as Config fields), trained by the"
            f" study on the train tracks (`{section['run']}`: {section['episodes']:,} episodes, {section['steps']:,}"
            f" steps, {section['wall_time']:.0f} s; {_solved(section)}). Its greedy action and the tuned pure pursuit ({pursuit} m) drive {RACE_LAPS} laps (lap 1 from rest,"
            f" lap 2 flying) from the same {section['seeds']} starts (reset seeds 0–{section['seeds'] - 1}) on each"
            f" held-out track. Laps: finished over the starts; lap times: medians over the starts, — where fewer"
            f" than half finished it. Peak a_y: the largest lateral acceleration of the centre of mass over the"
            f" starts that stayed on the track, — where none did (`pgmj validate car`'s measure,"
            f" `pgmj.checks.car_measure.lateral_acceleration`, 0.2 s window), in μg = {section['mu_g']:.2f} m/s²;"
            f" the 95th percentile shows the level held in the bends. The goals: PPO's median lap within"
            f" {100 * (LAP_TIME_GOAL - 1):.0f}% of the pure pursuit's or better, an unfinished lap the slowest;"
            f" the pure pursuit's peak a_y between {PEAK_AY_GOAL}·μg and the friction ceiling"
            f" {FRICTION_CEILING}·μg.", "", *table(section), ""]


def _solved(section) -> str:
    if section["solved_at"] is not None:
        return f"it met the laps criterion at episode {section['solved_at']:,}"
    return (f"the laps criterion not met; {100 * section['train_laps']:.0f}% of its last 20 training episodes"
            " finished")


def verdict(section) -> list[str]:
    """The finding in one paragraph: the medians against the goal, the laps finished, the pure pursuit's a_y."""
    if not section:
        return []
    medians, rows = section["median_lap_times"], section["rows"]
    goals = []
    for lap, label in ((0, "lap 1 (from rest)"), (1, "lap 2 (flying)")):
        ppo, pursuit = (medians[name][lap] for name in POLICIES)
        ppo_s, pursuit_s = (f"{m:.2f} s" if m is not None else "unfinished" for m in (ppo, pursuit))
        goals.append(f"{label} {ppo_s} against {pursuit_s}, {lap_goal(ppo, pursuit)[2]}")
    laps = "; ".join(f"{POLICIES[name]} {sum(r['laps'] for r in rows[name])}/{RACE_LAPS * len(rows[name])}"
                     for name in POLICIES)
    peaks = [peak_ay(rows["pure_pursuit"], track, section["mu_g"]) for track in section["tracks"]]
    judged = [p for p in peaks if p is not None]
    span = f"{min(judged):.2f}–{max(judged):.2f}·μg" if judged else "not measured"
    return [f"On the race's held-out tracks ({', '.join(section['tracks'])}; {section['seeds']} starts each), the"
            f" race PPO's ({section['steps']:,} steps of training) median laps against the tuned pure pursuit's (the goal: within 5% or better): "
            + "; ".join(goals) + f". Laps finished: {laps}. The pure pursuit's peak a_y {span} on the tracks"
            f" it stayed on (between {PEAK_AY_GOAL} and {FRICTION_CEILING}·μg on {sum(map(peak_ay_met, peaks))} of"
            f" {len(peaks)} tracks).", ""]
