"""The race's cross matrix and its fine-tuning (issue 31): does replacing the equations change what PPO learns on the
race, and does a cart-pole policy give the race's training a head start?

Declared before any run:

| what                | value                                                                                   |
|---------------------|-----------------------------------------------------------------------------------------|
| worlds              | `pgmj.study.plan.RACE_WORLDS`: the MuJoCo car (``f1tenth/race``, slip tyre), the kinematic bicycle and the saturating single track (``bicycle/race``, ``model`` ks / stl) |
| runs                | `pgmj.study.plan.race_jobs`: `budget.race_seeds` seeds of ``ppo:race`` a world on the train tracks, `budget.race_episodes` episodes each (no early stop), its policy kept every `budget.race_checkpoint_every` episodes |
| checkpoint selection| `select`, on the train tracks only: each kept policy drives every one of `pgmj.tasks.race.TRAIN_TRACKS` from the centre start, `RACE_LAPS` laps, in the world it trained in; the one with the most laps finished, then the lowest IQM of lap / floor, then the later episode, is the run's policy |
| evaluation          | each chosen policy greedy on every world: the budget's held-out tracks (`race_policies.held_out_tracks`) from the first `budget.race_cross_starts` of `EVALUATION_STARTS`, `RACE_LAPS` laps |
| per cell            | laps finished of attempted, Wilson 95% CI; finished laps over their floor, IQM with a bootstrap 95% CI stratified by track (`race_policies.policy_stats`) |
| fine-tuning         | `pgmj.study.plan.race_finetune_jobs`: the cart-pole PPO policies (``cartpole/balance``) trained on the race's train tracks through the identity view with the centreline pure pursuit's throttle (`pgmj.drivers.centreline.race_as_cartpole`), against as many seeds from scratch through the same view |
| fine-tuning, judged | the episodes to the laps criterion (Mann–Whitney, an unmet seed ranked above the cap: `findings.solving_test`); each run's policy chosen among its kept ones on the train tracks (`view_score`), then greedy, one lap from rest on each held-out track through the view (`race_transfer.drive_policy`, the race transfer's protocol), beside the sources as they are (zero-shot) |
"""

import json
import math
from pathlib import Path

import numpy as np

from pgmj.study import race_policies
from pgmj.study.plan import RACE_WORLD_LABELS, RACE_WORLDS, race_finetune_jobs, race_runs
from pgmj.tasks.race import RACE_LAPS
from pgmj.training import pool

SELECTION_START = 0  # the centre start of `EVALUATION_STARTS`: the train tracks' drives of `select`
TITLE = "Does replacing the equations change what PPO learns on the race? (the race's cross matrix)"
FINETUNE_TITLE = "Fine-tuning on the race"
TRAINING_WINDOW = 50  # the fine-tuning runs' first and last this many training races, finished counted: the head start


def world_of(name: str) -> dict:
    """`race_policies.drive`'s world (`race_env`'s) of a `RACE_WORLDS` name."""
    task, kwargs = RACE_WORLDS[name]
    return {"domain": task.split("/")[0], **kwargs}


def _rows(driver, track, starts) -> list:
    return race_policies.drive(driver, track, starts)["rows"]


def finished_runs(out, budget) -> list[dict]:
    """The race runs of `budget` that finished: {world, seed, folder}."""
    return [{"world": world, "seed": config.seed, "folder": folder} for world, config, folder in race_runs(out, budget)
            if (folder / "policy.pt").is_file() and (folder / "summary.json").is_file()]


def selection_score(stats: dict) -> tuple:
    """What `select` maximises: laps finished, then the lower lap / floor IQM (none finished: the worst)."""
    return stats["finished"], -(stats["iqm"] if stats["iqm"] is not None else math.inf)


def select(out, budget, workers: int = 1) -> dict:
    """Each finished race run's policy chosen among its kept ones (`pgmj.training.loop.kept_policies`) on the train
    tracks (module doc): {"runs": [{world, seed, run, policy, episode, candidates: [{episode, finished, attempted,
    iqm}]}], "tracks": the train tracks}."""
    from pgmj.study.seeds import run_name
    from pgmj.tasks.race import TRAIN_TRACKS
    from pgmj.training.loop import kept_policies

    out = Path(out)
    runs = finished_runs(out, budget)
    candidates = []
    for run in runs:
        kept = kept_policies(run["folder"]) or {json.loads((run["folder"] / "summary.json").read_text())["episodes"]:
                                                run["folder"] / "policy.pt"}
        candidates.append(sorted(kept.items()))
    calls = [(_rows, ({"kind": "ppo", "run": str(path), "world": world_of(run["world"])}, track, [SELECTION_START]))
             for run, kept in zip(runs, candidates) for _, path in kept for track in TRAIN_TRACKS]
    results = iter(pool.in_processes(calls, workers, "race selection"))
    chosen = []
    for run, kept in zip(runs, candidates):
        scored = []
        for episode, path in kept:
            rows = [row for _ in TRAIN_TRACKS for row in next(results)]
            stats = race_policies.policy_stats(rows)
            scored.append({"episode": episode, "policy": str(path), "finished": stats["finished"],
                           "attempted": stats["attempted"], "iqm": stats["iqm"]})
        best = max(scored, key=lambda s: (*selection_score(s), s["episode"]))
        chosen.append({"world": run["world"], "seed": run["seed"], "run": run_name(run["folder"], out),
                       "policy": run_name(best["policy"], out), "episode": best["episode"],
                       "candidates": [{k: v for k, v in s.items() if k != "policy"} for s in scored]})
    return {"runs": chosen, "tracks": list(TRAIN_TRACKS)}


def section(out, budget, selection, workers: int = 1) -> dict:
    """Every chosen race policy (`select`'s) greedy on every world of `budget.race_worlds` on the held-out tracks
    from the first `budget.race_cross_starts` starts: the cells (trained, evaluated) with `policy_stats` over the
    seeds together, and each seed's."""
    out = Path(out)
    tracks = race_policies.held_out_tracks(budget)
    starts = list(range(budget.race_cross_starts))
    worlds = list(budget.race_worlds)
    runs = selection["runs"] if selection else []
    calls = [(_rows, ({"kind": "ppo", "run": race_policies.chosen_policy(out, run), "world": world_of(target)}, track, starts))
             for run in runs for target in worlds for track in tracks]
    results = iter(pool.in_processes(calls, workers, "race cross"))
    rows = {}
    for run in runs:
        for target in worlds:
            rows[(run["world"], run["seed"], target)] = [row for _ in tracks for row in next(results)]
    cells = []
    for trained in worlds:
        seeds = sorted(run["seed"] for run in runs if run["world"] == trained)
        for target in worlds:
            together = [row for seed in seeds for row in rows[(trained, seed, target)]]
            per_seed = {seed: race_policies.policy_stats(rows[(trained, seed, target)]) for seed in seeds}
            cells.append({"trained": trained, "evaluated": target, "seeds": seeds,
                          **(race_policies.policy_stats(together) if together else {"starts": 0}),
                          "per_seed": {str(seed): {k: s[k] for k in ("finished", "attempted", "iqm")}
                                       for seed, s in per_seed.items()}})
    return {"worlds": worlds, "tracks": tracks, "starts": starts, "laps": RACE_LAPS, "cells": cells,
            "selection": selection}


def _cell_text(cell) -> str:
    if not cell.get("starts"):
        return "–"
    low, high = cell["finished_ci"]
    iqm = "–" if cell["iqm"] is None else f"{cell['iqm']:.3f} [{cell['iqm_ci'][0]:.3f}, {cell['iqm_ci'][1]:.3f}]"
    return f"{cell['finished']}/{cell['attempted']} [{100 * low:.0f}%, {100 * high:.0f}%] · {iqm}"


def finding(part) -> dict | None:
    """The race's cross matrix as a `pgmj.study.findings.Finding`'s fields: the protocol, the 3 × 3 table, and each
    run's chosen checkpoint; None without it."""
    if not part or not part.get("cells"):
        return None
    worlds, selection = part["worlds"], part["selection"]
    text = (f"`ppo:race` trained on each world's train tracks ({len({r['seed'] for r in selection['runs']})} seeds a"
            " world), each run's policy chosen among its kept checkpoints on the train tracks only"
            f" ({', '.join(selection['tracks'])}; the most laps finished, then the lowest lap / floor IQM), then each"
            f" chosen policy greedy on every world: {len(part['tracks'])} held-out tracks × {len(part['starts'])}"
            f" starts × {part['laps']} laps. A cell: laps finished of attempted [Wilson 95% CI] · the finished laps'"
            " time over the track's floor, IQM [bootstrap 95% CI]. Rows: trained on; columns: evaluated on. The floor"
            " is the car's, under its friction circle: the kinematic bicycle has no tyre to saturate, so a policy can"
            " lap it faster than the floor, which no car on tyres can.")
    table = ["| trained on | " + " | ".join(f"on {RACE_WORLD_LABELS[w]}" for w in worlds) + " |",
             "|---|" + "---|" * len(worlds)]
    for trained in worlds:
        mine = {c["evaluated"]: c for c in part["cells"] if c["trained"] == trained}
        table.append(f"| {RACE_WORLD_LABELS[trained]} | " + " | ".join(_cell_text(mine[w]) for w in worlds) + " |")
    table += ["", "The checkpoint each run kept (episode: train-track laps finished of attempted, lap / floor IQM):",
              ""]
    for run in selection["runs"]:
        shown = ", ".join(f"{c['episode']}: {c['finished']}/{c['attempted']}"
                          + (f" {c['iqm']:.3f}" if c["iqm"] is not None else "") for c in run["candidates"])
        table.append(f"- {RACE_WORLD_LABELS[run['world']]} seed {run['seed']}: episode {run['episode']} ({shown})")
    return {"title": TITLE, "question": "Does replacing the equations change what PPO learns on the race?",
            "verdict": verdict(part), "text": text, "table": tuple(table),
            "results": {"cells": [{k: c.get(k) for k in ("trained", "evaluated", "finished", "attempted", "iqm")}
                                  for c in part["cells"]]}}


def verdict(part) -> str:
    """One sentence: each world's policies on their own world against the other worlds."""
    if not part or not part.get("cells"):
        return ""
    parts = []
    for trained in part["worlds"]:
        own = next(c for c in part["cells"] if c["trained"] == trained and c["evaluated"] == trained)
        other = [c for c in part["cells"] if c["trained"] == trained and c["evaluated"] != trained and c.get("starts")]
        if not own.get("starts"):
            continue
        text = f"trained on {RACE_WORLD_LABELS[trained]}: {own['finished']}/{own['attempted']} laps on it"
        if other:
            text += (f", {sum(c['finished'] for c in other)}/{sum(c['attempted'] for c in other)} on the others ("
                     + ", ".join(f"{RACE_WORLD_LABELS[c['evaluated']]} {c['finished']}/{c['attempted']}" for c in other)
                     + ")")
        parts.append(text)
    return "; ".join(parts)


def finetune_outcomes(folder: str, tracks) -> dict:
    """A run's policy (a run folder or a policy file), greedy, one lap from rest through the race view on each of
    `tracks` (`race_transfer.drive_policy`): {track: outcome}."""
    import torch

    from pgmj.study import race_transfer
    from pgmj.training.policy_io import load_policy

    torch.set_num_threads(1)
    policy = load_policy(folder)
    return {track: race_transfer.drive_policy(policy, track, "identity", race_transfer.CONTROL_SEED)
            for track in tracks}


def view_score(outcomes: dict) -> tuple:
    """What the fine-tuning's selection maximises over a policy's train-track laps: laps finished, then the mean
    progress."""
    return (sum(o["finished"] for o in outcomes.values()),
            float(np.mean([min(o["progress"], 1.0) for o in outcomes.values()])))


def drives_row(start, every: list, floors, **fields) -> dict:
    """A fine-tuning row from `every` policy's {track: outcome}: laps finished, median progress and lap / floor."""
    drives = [d for outcomes in every for d in outcomes.values()]
    ratios = [d["lap_time"] / floors[t]["from_rest"] for outcomes in every for t, d in outcomes.items() if d["finished"]]
    return {"start": start, "seeds": len(every), "drives": len(drives), "finished": sum(d["finished"] for d in drives),
            "finished_per_seed": [sum(d["finished"] for d in outcomes.values()) for outcomes in every],
            "lap_ratio": float(np.median(ratios)) if ratios else None,
            "progress": float(np.median([min(d["progress"], 1.0) for d in drives])) if drives else None, **fields}


def finetune_section(out, budget, backend="local", workers=1, ray_address=None) -> dict:
    """Trains `plan.race_finetune_jobs` (the pool); chooses each run's policy among its kept ones on the train
    tracks (`view_score` of one lap from rest on each through the view); drives each chosen policy, and each
    source cart-pole policy as it is (zero-shot), on the held-out tracks (`finetune_outcomes`). Rows: the
    sources, the fine-tuned and the scratch seeds, with the episodes to the laps criterion and the chosen
    episodes."""
    from pgmj.drivers.racing_line import track_floors
    from pgmj.tasks.race import TRAIN_TRACKS
    from pgmj.training.loop import kept_policies
    from pgmj.training.run_files import read_metrics

    out = Path(out)
    jobs = race_finetune_jobs(out, budget)
    if not jobs:
        return {"rows": [], "failures": []}
    results = pool.run_jobs(jobs, backend, workers, ray_address, description="race fine-tuning",
                            evaluate_checkpoints=True)
    tracks = race_policies.held_out_tracks(budget)
    done = [(config, result) for (config, _), result in zip(jobs, results) if result["ok"]]
    candidates = [sorted((kept_policies(result["folder"]) or {result["summary"]["episodes"]:
                                                               Path(result["folder"]) / "policy.pt"}).items())
                  for _, result in done]
    scored = iter(pool.in_processes([(finetune_outcomes, (str(path), TRAIN_TRACKS))
                                              for kept in candidates for _, path in kept],
                                             workers, "race fine-tuning selection"))
    chosen = []
    for kept in candidates:
        scores = [(view_score(next(scored)), episode, path) for episode, path in kept]
        chosen.append(max(scores, key=lambda item: (*item[0], item[1])))
    sources = sorted({config.init_from for config, _ in done if config.init_from is not None})
    evaluated = pool.in_processes([(finetune_outcomes, (str(path), tracks)) for _, _, path in chosen]
                                           + [(finetune_outcomes, (source, tracks)) for source in sources], workers,
                                           "race fine-tuning evaluation")
    floors = track_floors(tracks)
    rows = [drives_row("zero-shot", evaluated[len(chosen):], floors, cap=budget.race_finetune_episodes,
                       episodes_per_seed=[])]
    for kind in ("finetune", "scratch"):
        mine = [k for k, (config, _) in enumerate(done) if (config.init_from is not None) == (kind == "finetune")]
        summaries = [done[k][1]["summary"] for k in mine]
        finished = [read_metrics(done[k][1]["folder"], "finished") for k in mine]
        window = min(TRAINING_WINDOW, budget.race_finetune_episodes)
        rows.append(drives_row(kind, [evaluated[k] for k in mine], floors, cap=budget.race_finetune_episodes,
                               episodes_per_seed=[s["episodes_to_solve"] if s["solved"] else None for s in summaries],
                               chosen_episodes=[chosen[k][1] for k in mine], window=window,
                               first_races=[int(f[:window].sum()) for f in finished],
                               last_races=[int(f[-window:].sum()) for f in finished]))
    failures = [{"folder": str(r["folder"]), "error": r["error"]} for r in results if not r["ok"]]
    return {"rows": rows, "tracks": tracks, "failures": failures, "view": "identity",
            "selection_tracks": list(TRAIN_TRACKS)}


def finetune_starts(part) -> dict:
    """{"finetune": row, "scratch": row} of the fine-tuning section's trained rows that hold seeds."""
    return {r["start"]: r for r in (part or {}).get("rows", ()) if r["seeds"] and r["start"] != "zero-shot"}


def criterion_median(row):
    """The median episode at which a start's seeds met the laps criterion and its bootstrap 95% CI, an unmet seed
    counted above the cap (`pgmj.training.stats.censored_median_ci`)."""
    from pgmj.training.stats import censored_median_ci

    return censored_median_ci(row["episodes_per_seed"], row["cap"])


def finetune_verdict(part, test=None) -> str:
    """The fine-tuning's verdict in a phrase: the seeds that met the laps criterion, the training races finished
    (first → last window) and the held-out laps, each start, and
    `test` ((z, p) of fine-tuned against scratch on the episodes to the criterion) where given."""
    rows = finetune_starts(part)
    if not rows:
        return ""

    def met(row):
        return f"{sum(e is not None for e in row['episodes_per_seed'])}/{row['seeds']} met the laps criterion"

    def races(row):  # the training races finished, first and last window (a section cached before them: none)
        if "first_races" not in row:
            return ""
        total = row["seeds"] * row["window"]
        return f", {sum(row['first_races'])}/{total} → {sum(row['last_races'])}/{total} training races finished"

    text = "; ".join(f"{kind}: {met(r)}{races(r)}, {r['finished']}/{r['drives']} held-out laps"
                     for kind, r in rows.items())
    zero = next((r for r in part["rows"] if r["start"] == "zero-shot" and r["seeds"]), None)
    if zero is not None:
        text += f"; the sources before fine-tuning {zero['finished']}/{zero['drives']}"
    if test is not None:
        z, p = test
        text += f"; Mann–Whitney on the episodes to the criterion z = {z:+.2f}, p = {p:.2g}"
    return text


def finetune_finding(part, test=None) -> dict | None:
    """Fine-tuning a cart-pole policy on the race against training from scratch, as a `findings.Finding`'s fields
    (`test` as in `finetune_verdict`); None without it."""
    from pgmj.training.stats import wilson_ci

    if not part or not part.get("rows"):
        return None
    text = ("The cart-pole PPO policies (`cartpole/balance`) trained on the race's train tracks through the identity"
            " view, the centreline pure pursuit's speed loop on the throttle (`pgmj.drivers.centreline."
            "race_as_cartpole`), against as many PPO seeds from scratch through the same view. Each run's policy is"
            " chosen among its kept checkpoints on the train tracks (one lap from rest on each through the view: the"
            " most laps finished, then the most progress). Each chosen policy, and each source as it is"
            f" (zero-shot), then drives one lap from rest on each of {len(part['tracks'])} held-out tracks through"
            " the view. The training races finished, of each seed's first and last ones, show the head start and"
            " whether it is kept.")
    table = ["| start | seeds | met the laps criterion (median episode [95% CI]) | training races finished, first"
             " / last (a seed each) | chosen episodes | held-out laps finished [Wilson 95% CI] | median progress |"
             " median lap / floor |", "|---|---|---|---|---|---|---|---|"]
    for row in part["rows"]:
        hits = sum(e is not None for e in row["episodes_per_seed"])
        low, high = wilson_ci(row["finished"], row["drives"]) if row["drives"] else (math.nan, math.nan)
        criterion = (f"{hits}/{row['seeds']} ({criterion_median(row)} of {row['cap']})" if row["episodes_per_seed"]
                     else "–")
        chosen = ", ".join(map(str, row.get("chosen_episodes", ()))) or "–"
        progress = "–" if row["progress"] is None else f"{row['progress']:.2f}"
        ratio = "–" if row["lap_ratio"] is None else f"{row['lap_ratio']:.2f}"
        races = ("–" if "first_races" not in row else f"{', '.join(map(str, row['first_races']))} / "
                 f"{', '.join(map(str, row['last_races']))} of {row['window']}")
        table.append(f"| {row['start']} | {row['seeds']} | {criterion} | {races} | {chosen} |"
                     f" {row['finished']}/{row['drives']} [{100 * low:.0f}%, {100 * high:.0f}%] | {progress} | {ratio} |")
    if part.get("failures"):
        table += ["", f"{len(part['failures'])} runs failed: "
                  + "; ".join(f"{f['folder']}: {f['error']}" for f in part["failures"])]
    return {"title": FINETUNE_TITLE, "question": "Does a cart-pole policy give the race's training a head start?",
            "verdict": finetune_verdict(part, test), "text": text, "table": tuple(table),
            "results": {"rows": part["rows"]}}
