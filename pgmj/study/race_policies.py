"""The study's race policies on held-out tracks, each lap beside the track's floor (issue 31).

The policies are the MuJoCo world's runs of `pgmj.study.plan.race_jobs`: `budget.race_seeds` seeds of pgmj's PPO
(``ppo:race``), trained by the training section's pool as ordinary runs of the plan (resumable, each a row of
seeds.csv), each exactly as

    pgmj train --task f1tenth/race --agent ppo:race --seed N --episodes 600 --criterion laps --keep-policies
               --checkpoint-every 100 --task-kwargs '{"track": "train"}' --out OUT/runs/race/race-mujoco/ppo-race/seedN

(a train track drawn at each reset; no early stop). **Which policy of a run is kept** is decided on the train
tracks only (`pgmj.study.race_cross.select`): each of its kept policies drives every train track, and the one with
the most laps finished, then the lowest lap / floor IQM, is the one judged here. No test track is seen before this
section, and every seed is reported (none is picked on a held-out track). The bicycle worlds' runs are the race's
cross matrix's (`pgmj.study.race_cross`).

Each policy (greedy: the Gaussian's mean on the run's own normalised observation), the baseline racing-line
follower (`pgmj.drivers.BASELINE`) and, where `budget.race_controls`, the controls (`CONTROLS`: the linear rule and
the centreline pure pursuit) drive `pgmj.tasks.race.RACE_LAPS` laps (the first from rest, then flying) from each of
`pgmj.tasks.race.EVALUATION_STARTS` on each of `pgmj.tasks.race.HELD_OUT_TRACKS` (none a train track), and on each
map of ``pgmj study --tracks DIR``, judged apart. The rows are `pgmj.drivers.evaluate`'s.

| figure, per policy | how                                                                         |
|--------------------|-----------------------------------------------------------------------------|
| laps finished      | finished over attempted (`RACE_LAPS` a start), Wilson 95% CI (`pgmj.training.stats.wilson_ci`) |
| unfinished laps    | a count; never a time                                                        |
| lap / floor        | each finished lap's time over its floor (lap 1 from rest, then flying): IQM, 95% bootstrap CI stratified by track (`pgmj.training.stats.iqm_ci`; a track's laps are resampled within it, so the CI is the spread of the laps driven, not of other tracks) |
| starts within      | starts whose every lap finished within `GOAL_RATIO` (and `BEST_SEED_RATIO`) × its floor |

The goal (issue 31), declared before the run and judged on the generated held-out tracks: the PPO seeds together
finish ≥ `GOAL_SHARE` of their (seed, start) pairs within `GOAL_RATIO` × the floor, and the best seed ≥ `GOAL_SHARE`
of its starts within `BEST_SEED_RATIO` × the floor.
"""

import json
import math
from pathlib import Path

import numpy as np

from pgmj.training import pool

from pgmj.tasks.race import RACE_LAPS

GOAL_SHARE = 0.95  # of the held-out starts ...
GOAL_RATIO = 1.10  # ... every lap within this × the floor, over the PPO seeds together (issue 31)
BEST_SEED_RATIO = 1.05  # ... and the best seed's within this (issue 31)
CONTROLS = ("linear-rule", "centreline-pure-pursuit")
POLICY_WORLD = "mujoco"  # the fixed car's PPO seeds are this section's; the bicycle worlds' are the cross matrix's
TITLE = "The race policies against the floor"
PATH_STRIDE = 5  # the recorded laps keep every 5th step's position (0.1 s): the map's lines, not a trajectory


def held_out_tracks(budget) -> list[str]:
    """The generated held-out tracks the budget judges on: the first `budget.race_tracks` of `HELD_OUT_TRACKS`."""
    from pgmj.tasks.race import HELD_OUT_TRACKS

    return list(HELD_OUT_TRACKS if budget.race_tracks is None else HELD_OUT_TRACKS[:budget.race_tracks])


def evaluation_starts(budget) -> list[int]:
    """The indices of `EVALUATION_STARTS` the budget drives from (all 5 unless `budget.race_starts`)."""
    from pgmj.tasks.race import EVALUATION_STARTS

    return list(range(len(EVALUATION_STARTS) if budget.race_starts is None else budget.race_starts))


def map_tracks(folder) -> list[str]:
    """The f1tenth_racetracks centreline CSVs of ``--tracks`` `folder`, sorted, each read (`Track.from_csv`) and
    checked now: a missing folder, one without CSVs or a bad map is one sentence (ValueError)."""
    from pgmj.tasks.race import race_track

    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"--tracks {folder}: no such folder")
    paths = sorted(folder.glob("*.csv"))
    if not paths:
        raise ValueError(f"--tracks {folder}: no *.csv file in it (f1tenth_racetracks centreline CSVs)")
    for path in paths:
        try:
            race_track(str(path))
        except (ValueError, OSError) as error:
            raise ValueError(f"--tracks {folder}: {path.name} is not a usable track: {error}") from None
    return [str(path.resolve()) for path in paths]


def track_name(track) -> str:
    """A track's name in the rows: a benchmark name as it is, a CSV by its file's stem."""
    return Path(track).stem if str(track).endswith(".csv") else str(track)


def drive(driver, track, starts, record=False) -> dict:
    """`driver` ({"kind": "ppo", "run": a run folder or policy file, optionally "world": `race_env`'s world, else
    the run's own} or {"kind": "driver", "name": NAME}) from each of `starts` on `track`: {"rows": `race_row`s,
    "path": the rear axle's [x, y] of the first start where `record`}."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # 64-wide layers: torch's intra-op threads only cost here
    try:
        return _drive(driver, track, starts, record)
    finally:  # in the study's own process (one worker) the sections after this one keep their threads
        torch.set_num_threads(threads)


def _drive(driver, track, starts, record) -> dict:
    from pgmj.drivers import make_driver
    from pgmj.drivers.evaluate import race_env, race_row

    if driver["kind"] == "ppo":
        from pgmj.tasks import parse_task
        from pgmj.training.policy_io import load_policy

        policy = load_policy(driver["run"])
        domain, _ = parse_task(policy.task)
        world = driver.get("world") or {"domain": domain, **{k: v for k, v in policy.config.get("task_kwargs", {}).items()
                                                            if k not in ("track", "laps")}}
    else:
        world = None
    rows, path = [], []
    for k, start in enumerate(starts):
        env = race_env(track, start, None, world)
        if driver["kind"] == "ppo":
            act, reset = (lambda observation: np.asarray(policy.act(observation, greedy=True))), None
        else:
            chosen = make_driver(driver["name"], env)
            act, reset = chosen.act, getattr(chosen, "reset", None)
        if record and k == 0:
            act = _recording(env, act, path)
        rows.append(race_row(env, act, reset, track_name(track), start))
    return {"rows": rows, "path": path}


def _recording(env, act, path):
    def recorded(observation):
        x, y = env.physics.planar_state()[:2]
        path.append([float(x), float(y)])
        return act(observation)
    return recorded


def policy_stats(rows, tracks=None) -> dict:
    """A policy's figures over `rows` (those of `tracks` where given): laps finished of attempted and its Wilson
    95% CI, the unfinished count, the IQM of the finished laps' ratios to the floor with its bootstrap 95% CI
    (stratified by track; None where no lap finished), and the starts within `GOAL_RATIO` and `BEST_SEED_RATIO`."""
    from pgmj.training.stats import iqm_ci, wilson_ci

    rows = [row for row in rows if tracks is None or row["track"] in tracks]
    attempted = RACE_LAPS * len(rows)
    finished = sum(len(row["ratios"]) for row in rows)
    strata = {}
    for row in rows:
        strata.setdefault(row["track"], []).extend(row["ratios"])
    strata = [values for values in strata.values() if values]
    iqm = iqm_ci(strata) if strata else None
    low, high = wilson_ci(finished, attempted) if attempted else (math.nan, math.nan)

    def within(limit):  # the starts whose every lap finished within `limit` × its floor
        return sum(len(row["ratios"]) == RACE_LAPS and max(row["ratios"]) <= limit for row in rows)

    return {"starts": len(rows), "attempted": attempted, "finished": finished, "unfinished": attempted - finished,
            "finished_ci": [low, high], "iqm": None if iqm is None else float(iqm.iqm),
            "iqm_ci": None if iqm is None else [float(iqm.low), float(iqm.high)],
            "within_goal": within(GOAL_RATIO), "within_best": within(BEST_SEED_RATIO)}


def judge(policies) -> dict:
    """The goal on the PPO seeds' held-out figures (`policy_stats` as each policy's ``held_out``): the share of
    (seed, start) pairs within `GOAL_RATIO`, the best seed (the most starts within `BEST_SEED_RATIO`, then the
    lowest IQM) and its share; each met or not. None where no PPO seed was evaluated."""
    seeds = [p for p in policies if p["kind"] == "ppo" and p.get("held_out", {}).get("starts")]
    if not seeds:
        return None
    starts = sum(p["held_out"]["starts"] for p in seeds)
    share = sum(p["held_out"]["within_goal"] for p in seeds) / starts
    best = max(seeds, key=lambda p: (p["held_out"]["within_best"] / p["held_out"]["starts"],
                                     -(p["held_out"]["iqm"] if p["held_out"]["iqm"] is not None else math.inf)))
    best_share = best["held_out"]["within_best"] / best["held_out"]["starts"]
    return {"share": share, "met": share >= GOAL_SHARE, "best": best["name"], "best_share": best_share,
            "best_met": best_share >= GOAL_SHARE, "seeds": len(seeds), "starts": starts}


def _training(folder, out) -> dict:
    from pgmj.training.run_files import read_metrics

    summary = json.loads((folder / "summary.json").read_text())
    evaluation = summary.get("evaluation") or {}
    from pgmj.study.seeds import run_name

    return {"run": run_name(folder, out),
            "episodes": summary["episodes"], "steps": int(read_metrics(folder, "length").sum()),
            "wall_time": summary["wall_time"], "solved_at": summary["episodes_to_solve"] if summary["solved"] else None,
            "train_greedy": evaluation.get("mean")}


def chosen_policy(out, selected: dict) -> str:
    """The chosen policy file of one of `pgmj.study.race_cross.select`'s runs, as a path."""
    path = Path(selected["policy"])
    return str(path if path.is_absolute() else Path(out) / path)


def section(out: Path, budget, maps=(), workers: int = 1, selection=None) -> dict:
    """The race policies of `budget` (`plan.race_jobs`, trained by the training section) that finished, the
    baseline and (where `budget.race_controls`) the controls, each on the held-out tracks and `maps`
    (`map_tracks`' CSVs) from the budget's starts, in `workers` processes; each policy's figures (`policy_stats`)
    and the goal (`judge`)."""
    from pgmj.drivers import BASELINE
    from pgmj.study.plan import RACE_TASK, race_jobs

    out = Path(out)
    tracks, maps, starts = held_out_tracks(budget), list(maps), evaluation_starts(budget)
    policies, missing = [], []
    chosen = {run["seed"]: run for run in (selection or {}).get("runs", ()) if run["world"] == POLICY_WORLD}
    for config, folder in race_jobs(out, budget):
        if config.task != RACE_TASK:
            continue  # the bicycle worlds' runs: the race's cross matrix (`pgmj.study.race_cross`)
        if (folder / "policy.pt").is_file() and (folder / "summary.json").is_file():
            run = chosen.get(config.seed)
            source = chosen_policy(out, run) if run else str(folder)
            policies.append({"name": f"PPO seed {config.seed}", "kind": "ppo", "seed": config.seed,
                             "source": {"kind": "ppo", "run": source}, **_training(folder, out),
                             "chosen_episode": run["episode"] if run else None,
                             "policy": run["policy"] if run else _training(folder, out)["run"]})
        else:
            missing.append(config.seed)  # its run failed: the training table says why
    for name in (BASELINE,) + (CONTROLS if budget.race_controls else ()):
        policies.append({"name": name, "kind": "driver", "source": {"kind": "driver", "name": name}})
    every = tracks + maps
    tasks = [(k, track) for k in range(len(policies)) for track in every]
    driven = pool.in_processes([(drive, (policies[k]["source"], track, starts, track == every[0])) for k, track in tasks],
                          workers, "race", "track")
    results = dict(zip(tasks, driven))
    names = [track_name(t) for t in maps]
    for k, policy in enumerate(policies):
        policy.pop("source")
        policy["rows"] = [row for track in every for row in results[(k, track)]["rows"]]
        policy["held_out"] = policy_stats(policy["rows"], tracks)
        if maps:
            policy["maps"] = policy_stats(policy["rows"], names)
    paths = {track_name(every[0]): {p["name"]: results[(k, every[0])]["path"][::PATH_STRIDE]
                                    for k, p in enumerate(policies)}}
    floors = {row["track"]: row["floor"] for row in policies[0]["rows"]}  # each row carries its track's floor
    return {"tracks": tracks, "maps": names, "map_files": maps, "starts": starts, "laps": RACE_LAPS,
            "policies": policies, "missing": missing, "floors": floors, "paths": paths, "goal": judge(policies)}


def _ratio(value) -> str:
    return "–" if value is None else f"{value:.3f}"


def _percent(value) -> str:
    return "–" if value is None or not math.isfinite(value) else f"{100 * value:.0f}%"


def policy_line(policy, key="held_out") -> str:
    """A policy's row of the table: laps finished [CI], unfinished, IQM lap / floor [CI], starts within."""
    s = policy[key]
    low, high = s["finished_ci"]
    iqm = "–" if s["iqm"] is None else f"{s['iqm']:.3f} [{s['iqm_ci'][0]:.3f}, {s['iqm_ci'][1]:.3f}]"
    if policy["kind"] == "ppo":
        solved = (f"laps criterion at episode {policy['solved_at']:,}" if policy["solved_at"] is not None
                  else f"criterion not met in {policy['episodes']:,} episodes")
        # the loop's wall_time is its batch's clock: the seeds of one (agent, task) group train together
        training = f"{policy['steps']:,} steps ({policy['wall_time']:.0f} s, its batch's wall time); {solved}"
        if policy.get("chosen_episode") is not None:
            training += f"; chosen: episode {policy['chosen_episode']:,}"
    else:
        training = "baseline" if policy["name"] == "racing-line" else "control"
    return (f"| {policy['name']} | {s['finished']}/{s['attempted']} [{_percent(low)}, {_percent(high)}] |"
            f" {s['unfinished']} | {iqm} | {s['within_goal']}/{s['starts']} | {s['within_best']}/{s['starts']} |"
            f" {training} |")


HEADER = ("| policy | laps finished [Wilson 95% CI] | unfinished laps | lap / floor, IQM [bootstrap 95% CI] |"
          f" starts within {GOAL_RATIO:.2f}× | starts within {BEST_SEED_RATIO:.2f}× | training |",
          "|---|---|---|---|---|---|---|")


def goal_words(goal) -> str:
    """The goal judged, in words."""
    if goal is None:
        return "no PPO seed evaluated: undecided"
    return (f"{100 * goal['share']:.0f}% of the PPO seeds' starts within {GOAL_RATIO:.2f}× the floor"
            f" ({'met' if goal['met'] else 'not met'}; goal ≥ {100 * GOAL_SHARE:.0f}%), the best seed"
            f" ({goal['best']}) {100 * goal['best_share']:.0f}% within {BEST_SEED_RATIO:.2f}×"
            f" ({'met' if goal['best_met'] else 'not met'})")


def finding(section, figure=None) -> list[str]:
    """The report's section on the race policies: how they were trained and judged, a row a policy, the floors,
    the real maps where given, and `figure` (the laps drawn on the first held-out track) where given."""
    if not section or "policies" not in section:
        return []  # absent, or cached by the section's earlier form (re-made on the next run)
    starts, tracks = len(section["starts"]), section["tracks"]
    lines = [f"### {TITLE}", "",
             f"Each PPO seed (`ppo:race`, trained by the study on the train tracks, its policy chosen among its"
             f" checkpoints on the train tracks) and the classical drivers drive {section['laps']} laps from {starts} starts (`EVALUATION_STARTS`) on each of"
             f" {len(tracks)} held-out tracks ({', '.join(tracks)}).",
             f"A lap's ratio is its time over the track's floor (`pgmj.reference.lap_time`): lap 1 from rest, lap 2"
             f" flying. Unfinished laps are counted, never timed. The goal, declared before the runs: ≥ {100 * GOAL_SHARE:.0f}% of"
             f" the PPO seeds' starts within {GOAL_RATIO:.2f}× the floor, the best seed's within {BEST_SEED_RATIO:.2f}×."
             f" Measured: {goal_words(section['goal'])}.", "",
             *HEADER, *(policy_line(p) for p in section["policies"]), ""]
    if section.get("missing"):
        lines += [f"Seeds without a finished run: {', '.join(map(str, section['missing']))}.", ""]
    floors = section["floors"]
    lines += ["| track | floor from rest / flying (s) |", "|---|---|",
              *(f"| {t} | {floors[t]['from_rest']:.2f} / {floors[t]['flying']:.2f} |"
                for t in tracks + section["maps"]), ""]
    if section["maps"]:
        lines += [f"On the maps of `--tracks` ({', '.join(section['maps'])}), judged apart:", "", *HEADER,
                  *(policy_line(p, "maps") for p in section["policies"]), ""]
    if figure:
        lines += [f"![laps on {tracks[0]}]({figure})", ""]
    return lines
