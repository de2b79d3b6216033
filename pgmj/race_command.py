"""`pgmj race`: a classical driver, or a trained policy's run folder, on race tracks, each lap beside the floor.

    pgmj race --track ginkgo --driver baseline
    pgmj race --track test --driver centreline-pure-pursuit --starts 3 --json
    pgmj race --track held-out --driver RUN_DIR --starts 5
    pgmj race --track my_map.csv --driver runs/race_ppo

`--track`: a benchmark name (`pgmj.tasks.race.RACE_TRACKS`), ``train``, ``test`` or ``held-out`` (each set's
tracks: the 6 train tracks, the 4 test tracks, the study's 12 held-out tracks), a generator
seed, or an f1tenth_racetracks centreline CSV; repeatable. `--driver`: ``baseline`` (the best classical racer,
`pgmj.drivers.BASELINE`), a name of `pgmj.drivers.RACE_DRIVERS`, or a training run folder (its policy loaded by
`pgmj.training.policy_io`, greedy). Per (track, start) it prints the laps, the lap times, where and why the car
left the track, the track's floor from rest and flying (`pgmj.reference.lap_time`) and each lap's ratio to it;
`--json` prints the rows (`pgmj.drivers.evaluate`) as a JSON list. The time limit is what the laps need
(`pgmj.tasks.race.time_limit_for`). A bad track is one sentence and exit status 2.
"""

import json
from pathlib import Path


def add_arguments(parser):
    parser.add_argument("--track", action="append", required=True,
                        help="a benchmark track name, 'train', 'test', 'held-out', a seed, or an f1tenth_racetracks CSV"
                             " (repeatable)")
    parser.add_argument("--driver", default="baseline",
                        help="baseline (the best classical racer), a classical driver's name, a run folder, or a policy "
                             "file (policy.pt, policies/episode-N.pt)")
    parser.add_argument("--starts", type=int, default=1, help="starts per track (reset seeds 0, 1, ...; default 1)")
    parser.add_argument("--laps", type=int, default=None, help="laps per start (default: the race's 2)")
    parser.add_argument("--json", action="store_true", help="print the rows as a JSON list")


def tracks_of(words) -> list:
    """The tracks `--track` names: set names expanded, seeds as ints, the rest as given (names and CSV paths)."""
    from pgmj.tasks.race import HELD_OUT_TRACKS, RACE_TRACKS, TEST_TRACKS, TRAIN_TRACKS, race_track

    sets = {"train": TRAIN_TRACKS, "test": TEST_TRACKS, "held-out": HELD_OUT_TRACKS}
    out = []
    for word in words:
        if word in sets:
            out += list(sets[word])
        elif word.lstrip("-").isdigit():
            out.append(int(word))
        elif word in RACE_TRACKS or word.endswith(".csv"):
            if word.endswith(".csv") and not Path(word).is_file():
                raise ValueError(f"--track {word}: no such file")
            try:
                race_track(word)  # a bad map: its one sentence now, before any driving
            except ValueError as error:
                raise ValueError(f"--track {word}: {error}") from None
            out.append(word)
        else:
            raise ValueError(f"--track {word!r} is none of {', '.join(RACE_TRACKS)}, 'train', 'test', 'held-out', a seed or"
                             " a .csv")
    return out


def policy_rows(folder, tracks, starts, laps) -> list[dict]:
    """A trained race policy's rows: its run's task settings (less the track and laps), greedy."""
    import numpy as np

    from pgmj.drivers.evaluate import race_env, race_row
    from pgmj.tasks import parse_task
    from pgmj.training.policy_io import load_policy

    policy = load_policy(folder)
    if policy.task.startswith("gym:"):
        raise ValueError(f"--driver {folder}: its run trained on the Gymnasium id {policy.task}; pgmj race drives"
                         " pgmj's own race tasks (f1tenth/race, bicycle/race)")
    domain, task = parse_task(policy.task)
    if task != "race":
        raise ValueError(f"--driver {folder}: its run trained on {policy.task}, not a race")
    world = {k: v for k, v in policy.config.get("task_kwargs", {}).items() if k not in ("track", "laps")}
    rows = []
    for track in tracks:
        for start in starts:
            env = race_env(track, start, laps, {"domain": domain, **world})
            rows.append(race_row(env, lambda observation: np.asarray(policy.act(observation, greedy=True)),
                                 track_name=track if isinstance(track, str) else str(track), start=start))
    return rows


def _left(row) -> str:
    left = row["left_track"]
    if left is None:
        return "—" if row["finished"] else "time limit"
    return f"{left['corner']} corner over the {left['edge']} edge at {left['arc']:.1f} m, {left['time']:.2f} s"


def table(rows) -> list[str]:
    lines = ["| track | start | laps | lap times (s) | floor from rest / flying (s) | lap / floor | left the track |",
             "|---|---|---|---|---|---|---|"]
    for row in rows:
        times = ", ".join(f"{t:.2f}" for t in row["lap_times"]) or "—"
        ratios = ", ".join(f"{r:.3f}" for r in row["ratios"]) or "—"
        floor = row["floor"]
        lines.append(f"| {row['track']} | {row['start']} | {row['laps']} | {times} | {floor['from_rest']:.2f} /"
                     f" {floor['flying']:.2f} | {ratios} | {_left(row)} |")
    return lines


def run(args) -> int:
    from pgmj.drivers import BASELINE, RACE_DRIVERS

    if args.starts < 1:
        raise ValueError(f"--starts must be at least 1, got {args.starts}")
    if args.laps is not None and args.laps < 1:
        raise ValueError(f"--laps must be at least 1, got {args.laps}")
    tracks = tracks_of(args.track)
    starts = range(args.starts)
    if args.driver in ("baseline",) + RACE_DRIVERS:
        from pgmj.drivers.evaluate import race_rows

        name = BASELINE if args.driver == "baseline" else args.driver
        rows = race_rows(name, tracks, starts, laps=args.laps)
    elif Path(args.driver).is_dir() or Path(args.driver).is_file():  # a run folder, or a policy.pt of one
        name = args.driver
        rows = policy_rows(args.driver, tracks, starts, args.laps)
    else:
        raise ValueError(f"--driver {args.driver!r} is neither baseline, one of {', '.join(RACE_DRIVERS)}, a run"
                         " folder nor a policy file")
    for row in rows:
        row["floor"] = {k: float(v) for k, v in row["floor"].items()}
    if args.json:
        print(json.dumps(rows, indent=1, allow_nan=False))
        return 0
    print(f"## {name} (floors: `pgmj.reference.lap_time`, the point mass on the minimum-curvature line)\n")
    print("\n".join(table(rows)))
    done = sum(row["laps"] for row in rows)
    print(f"\nLaps finished: {done}" + (" (every start finished)" if all(r["finished"] for r in rows) else
                                      f"; {sum(not r['finished'] for r in rows)} of {len(rows)} starts did not finish"))
    return 0
