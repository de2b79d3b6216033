"""Transfer to the race: a cart-pole policy steers ``f1tenth/race`` while the race baseline holds the speed.

The policy sees the race's (e_y, ė_y, e_ψ, ė_ψ) as cart-pole's (x, ẋ, θ, θ̇), through the lane transfer's
views (`pgmj.tasks.views.RaceView`), and its action becomes the steering target; the throttle is the tuned
centreline pure pursuit's (`pgmj.drivers.centreline.CentrelinePurePursuit` at `PURE_PURSUIT_TUNED`: its
curvature speed profile and speed loop), so that the cart-pole policy only steers:

| cart-pole                | race (``f1tenth/race``)                                                  |
|--------------------------|--------------------------------------------------------------------------|
| (x, ẋ, θ, θ̇)             | (e_y, ė_y, e_ψ, ė_ψ) × `transfer.limits_scale` (half-width 1.1 m, the lane's heading limit 0.5 rad) |
| action 0 / 1             | φ target +φ_max / −φ_max (`f1tenth.LANE_STEER_BY_ACTION`)                 |
| force F in ±10 N         | φ target −F/10 · φ_max (`f1tenth.CARTPOLE_FORCE_SIGN_OF_STEER`)           |
| —                        | a: the pure pursuit's, from the observed curvature ahead                 |

Declared before any run (`RACE_TRANSFER`): both views and the sign-flipped negative control, on the
held-out `TEST_TRACKS`, one lap from rest (`RACE_TRANSFER_LAPS`), the 60 s time limit. Beside the
cart-pole policies, the controls steer through the same mapping with the same throttle (`CONTROLS`: the
rules of `pgmj.drivers.lane`, k tuned on the `TRAIN_TRACKS`), and two drivers drive alone (`ALONE`): the pure
pursuit and the linear rule (`pgmj.drivers.centreline.LinearRule`, linear in the lane state). The
outcome of a policy on a track: finished (the lap done, the track never left), the progress along the
centreline before it left (a fraction of the lap) and the lap time.
"""

import numpy as np
from dm_env import specs

from pgmj.drivers.centreline import PURE_PURSUIT_TUNED, CentrelinePurePursuit, LinearRule, race_view
from pgmj.drivers.lane import K_GRID, rule
from pgmj.drivers.lane import tune_k as best_k
from pgmj.drivers.laps import drive_race
from pgmj.study.transfer import NEGATIVE_CONTROL, VIEWS

RACE_TRANSFER = VIEWS + (NEGATIVE_CONTROL,)  # the views, declared before the runs
RACE_TRANSFER_LAPS = 1  # a lap from rest a track: the question is whether it is finished at all
CONTROLS = ("random", "constant left", "sign(e_ψ)", "sign(e_ψ + k·ė_ψ)")
ALONE = {"pure pursuit": lambda: CentrelinePurePursuit(**PURE_PURSUIT_TUNED), "linear rule": LinearRule}
REFERENCES = tuple(ALONE) + CONTROLS  # the references' rows, in the tables' order
CONTROL_SEED = 3000  # the random control's draws and every episode's start: neither training's nor the lane's


def race_env(track, seed, laps=RACE_TRANSFER_LAPS):
    from pgmj.tasks import load

    return load("f1tenth", "race", task_kwargs={"track": track, "laps": laps, "random": seed})


def outcome(env, row=None) -> dict:
    """A finished episode's outcome from the race's `step_info` (or `drive_race`'s `row` of it)."""
    info = env.task.step_info() if row is None else row
    laps = env.task.laps
    return {"finished": info["laps"] >= laps, "progress": info["progress"] / (laps * env.task.track.length),
            "lap_time": info["lap_times"][0] if info["lap_times"] else None}


def drive(act, track, scale, continuous, seed) -> dict:
    """One lap of `track` steered by ``act(view observation)`` through `RaceView`; its `outcome`."""
    view = race_view(race_env(track, seed), scale, continuous)
    return outcome(view.lane_env, drive_race(view, lambda observation: act(observation["state"])))


def drive_policy(policy, track, scale, seed) -> dict:
    """`drive` with a trained cart-pole policy, greedy (`pgmj.training.policy_io.Policy.act`)."""
    continuous = not isinstance(policy.action_spec, specs.DiscreteArray)
    return drive(lambda state: policy.act(np.asarray(state, dtype=np.float32)), track, scale, continuous, seed)


def alone(name, track, seed) -> dict:
    """The driver `name` of `ALONE` (steering and throttle): a reference lap."""
    env = race_env(track, seed)
    return outcome(env, drive_race(env, ALONE[name]().act))


def control(name, track, k=0.0) -> dict:
    """A rule of `pgmj.drivers.lane` steering on the unscaled race state, with the pure pursuit's throttle."""
    return drive(rule(name, k, seed=CONTROL_SEED), track, "identity", False, CONTROL_SEED)


def tune_k(tracks) -> float:
    """The k of `K_GRID` with the most mean progress over `tracks` (`pgmj.drivers.lane.tune_k`)."""
    return best_k(lambda k: np.mean([control("sign(e_ψ + k·ė_ψ)", track, k)["progress"] for track in tracks]), K_GRID)


def references(train_tracks, test_tracks) -> list[dict]:
    """The drivers alone (`ALONE`) and each control on every test track: rows {policy, k, track, outcome...}."""
    k = tune_k(train_tracks)
    rows = [{"policy": name, "k": None, "track": t, **alone(name, t, CONTROL_SEED)} for name in ALONE
            for t in test_tracks]
    for name in CONTROLS:
        gain = k if name == "sign(e_ψ + k·ė_ψ)" else 0.0
        rows += [{"policy": name, "k": gain if gain else None, "track": t, **control(name, t, gain)}
                 for t in test_tracks]
    return rows


def policy_outcomes(folder, tracks) -> dict:
    """One run's policy on every track through every declared view: {"VIEW@TRACK": outcome}, and whether it
    solved its own cart-pole."""
    import json
    from pathlib import Path

    import torch

    from pgmj.training.policy_io import load_policy

    torch.set_num_threads(1)  # one process a core
    policy = load_policy(folder)
    outcomes = {f"{scale}@{track}": drive_policy(policy, track, scale, CONTROL_SEED)
                for scale in RACE_TRANSFER for track in tracks}
    solved = bool(json.loads((Path(folder) / "summary.json").read_text()).get("solved"))
    return {"outcomes": outcomes, "solved": solved}


def summarise(results, pairs, seeds, tracks, floors=None) -> list[dict]:
    """Rows (source, agent, view): finished laps of the solved sources' policies over `tracks`, counted; with
    `floors` ({track: {"from_rest": s, ...}}), the median of each finished lap over its track's floor from rest."""
    rows = []
    for source, agent in pairs:
        done = [results[(source, agent, seed)] for seed in range(seeds) if (source, agent, seed) in results]
        kept = [r for r in done if r["solved"]]
        for scale in RACE_TRANSFER:
            drives = [r["outcomes"][f"{scale}@{track}"] for r in kept for track in tracks]
            times = [d["lap_time"] for d in drives if d["finished"]]
            ratios = [r["outcomes"][f"{scale}@{track}"]["lap_time"] / floors[track]["from_rest"]
                      for r in kept for track in tracks if floors and r["outcomes"][f"{scale}@{track}"]["finished"]]
            rows.append({"source": source, "agent": agent, "scale": scale, "seeds": len(done),
                         "dropped": len(done) - len(kept), "drives": len(drives),
                         "finished": sum(d["finished"] for d in drives),
                         "progress": float(np.median([min(d["progress"], 1.0) for d in drives])) if drives else None,
                         "lap_time": float(np.median(times)) if times else None,
                         "lap_ratio": float(np.median(ratios)) if ratios else None})
    return rows


def finding(section) -> list[str]:
    """The report's paragraph and table for `section` (`pgmj.study.study.race_transfer_section`'s dict)."""
    from pgmj.training.stats import wilson_ci

    if not section or not section.get("rows"):
        return []

    def count(k, n):
        if not n:
            return "—"
        low, high = wilson_ci(k, n)
        return f"{k}/{n} [{100 * low:.0f}%, {100 * high:.0f}%]"

    def decimals(value):
        return "—" if value is None else f"{value:.2f}"

    tracks = section["tracks"]
    lines = ["### Transfer to the race", "",
             f"A cart-pole policy steers `f1tenth/race` on the held-out tracks ({', '.join(tracks)}), one lap from"
             " rest each, through the lane transfer's views, while the tuned pure pursuit's speed profile drives the"
             " throttle (`pgmj.study.race_transfer`). Finished: the lap done without leaving the track, over"
             " policies × tracks, with a Wilson 95% CI; only policies that solved their own cart-pole count (the"
             " others are dropped, and counted). Progress: the median fraction of the lap before the car left."
             + floors_sentence(section.get("floors")), "",
             "| policy | view | seeds (dropped) | finished [95% CI] | median progress | median lap time (s) |"
             " median lap / floor |",
             "|---|---|---|---|---|---|---|"]
    for row in section["rows"]:
        lines.append(f"| `{row['agent']}` from `{row['source']}` | {row['scale']} | {row['seeds'] - row['dropped']}"
                     f" ({row['dropped']}) | {count(row['finished'], row['drives'])} | "
                     f"{decimals(row['progress'])} | {decimals(row['lap_time'])} | {decimals(row.get('lap_ratio'))} |")
    for name in REFERENCES:
        mine = [r for r in section["references"] if r["policy"] == name]
        times = [r["lap_time"] for r in mine if r["finished"]]
        floors = section.get("floors") or {}
        ratios = [r["lap_time"] / floors[r["track"]]["from_rest"] for r in mine if r["finished"] and r["track"] in floors]
        k = next((r["k"] for r in mine if r["k"] is not None), None)
        label = name if k is None else f"{name}, k = {k:g} s (tuned on the train tracks)"
        lines.append(f"| {label} | — | — | {count(sum(r['finished'] for r in mine), len(mine))} | "
                     f"{decimals(float(np.median([min(r['progress'], 1.0) for r in mine])))} | "
                     f"{decimals(float(np.median(times)) if times else None)} |"
                     f" {decimals(float(np.median(ratios)) if ratios else None)} |")
    return lines + [""]


def floors_sentence(floors) -> str:
    """The floors the lap times are set beside, as a sentence ('' without them)."""
    if not floors:
        return ""
    listed = ", ".join(f"{track} {floor['from_rest']:.2f} s" for track, floor in floors.items())
    return (" Each lap is set beside its track's floor from rest (`pgmj.reference.lap_time`: a point mass on the"
            f" minimum-curvature line): {listed}.")


def section(out, budget, seeds, workers=1) -> dict:
    """The study's race transfer: every cart-pole run's policy of the zero-shot's pairs on the `TEST_TRACKS`,
    in `workers` processes (each policy's drives have their own seeds, so the figures do not depend on them),
    and the references."""
    from concurrent.futures import ProcessPoolExecutor
    from pgmj.training.pool import pool_context

    from pgmj.study.plan import CONTINUOUS_AGENTS, DISCRETE_AGENTS, TRANSFER_SOURCE, run_folder
    from pgmj.drivers.racing_line import track_floors
    from pgmj.tasks.race import TEST_TRACKS, TRAIN_TRACKS

    planned = {(task, agent) for task, _, agents in budget.training_plan() for agent in agents}
    pairs = [(TRANSFER_SOURCE, agent) for agent in DISCRETE_AGENTS]
    pairs += [("cartpole/balance_continuous", agent) for agent in CONTINUOUS_AGENTS]
    pairs = [pair for pair in pairs if pair in planned]
    jobs = [(source, agent, seed) for source, agent in pairs for seed in range(seeds)
            if (run_folder(out, source, agent, seed) / "policy.pt").is_file()]
    with ProcessPoolExecutor(max_workers=max(1, workers), mp_context=pool_context()) as executor:
        futures = {job: executor.submit(policy_outcomes, str(run_folder(out, *job)), TEST_TRACKS) for job in jobs}
        references_future = executor.submit(references, TRAIN_TRACKS, TEST_TRACKS)
        results = {job: future.result() for job, future in futures.items()}
        reference_rows = references_future.result()
    floors = track_floors(TEST_TRACKS)
    return {"tracks": list(TEST_TRACKS), "rows": summarise(results, pairs, seeds, TEST_TRACKS, floors),
            "references": reference_rows, "floors": floors}


def verdict(section) -> list[str]:
    """The finding in one paragraph: each view's finished laps over every solved source, beside the references."""
    from pgmj.training.stats import wilson_ci

    if not section or not section.get("rows"):
        return []
    parts = []
    for scale in RACE_TRANSFER:
        rows = [r for r in section["rows"] if r["scale"] == scale]
        k, n = sum(r["finished"] for r in rows), sum(r["drives"] for r in rows)
        low, high = wilson_ci(k, n) if n else (0.0, 1.0)
        label = f"{scale} (negative control)" if scale == NEGATIVE_CONTROL else scale
        parts.append(f"{label} {k}/{n} [{100 * low:.0f}%, {100 * high:.0f}%]")
    references = []
    for name in REFERENCES:
        mine = [r for r in section["references"] if r["policy"] == name]
        references.append(f"{name} {sum(r['finished'] for r in mine)}/{len(mine)}")
    return ["On the race (held-out tracks, one lap from rest, the pure pursuit's throttle; `pgmj.study.race_transfer`),"
            " the laps finished by the cart-pole policies that solved their own task, all agents together: "
            + "; ".join(parts) + ". The references on the same tracks: " + "; ".join(references) + ".", ""]
