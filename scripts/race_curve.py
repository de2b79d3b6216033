"""The race's learning curve from a pgmj run's metrics.csv: its training episodes binned by env step.

    pgmj train --task f1tenth/race --agent ppo:race --out runs/race
    python scripts/race_curve.py runs/race [--bins 10]

Per bin of env steps (the episodes' lengths summed): the episodes that ended in it, their mean progress along
the centreline (m), the share that finished at least one lap and every lap (``finished``), the share that left
the track, the mean speed along the centreline (progress over the episode's time, at the race's 50 Hz), and the
training's steps per second over the bin (wall_time: the run's own clock).
"""

import argparse
from pathlib import Path

import numpy as np


def curve_table(columns: dict, bins: int, control_timestep: float) -> str:
    """A markdown table of a run's metrics `columns` ({name: values}) in `bins` equal spans of env steps."""
    steps = np.cumsum(columns["length"])
    edges = np.linspace(0, steps[-1], bins + 1)
    lines = ["| steps | episodes | progress (m) | ≥ 1 lap | every lap | off track | speed (m/s) | steps/s |",
             "|---|---|---|---|---|---|---|---|"]
    wall = columns["wall_time"]
    for low, high in zip(edges[:-1], edges[1:]):
        chosen = (steps > low) & (steps <= high)
        if not chosen.any():
            continue
        first, last = np.flatnonzero(chosen)[[0, -1]]
        before_steps, before_wall = (steps[first - 1], wall[first - 1]) if first else (0, 0.0)
        rate = (steps[last] - before_steps) / max(wall[last] - before_wall, 1e-9)
        progress, length = columns["progress"][chosen], columns["length"][chosen]
        lines.append(f"| {low / 1e3:.0f}k–{high / 1e3:.0f}k | {chosen.sum()} | {progress.mean():.1f} |"
                     f" {np.mean(columns['laps'][chosen] >= 1):.2f} | {np.mean(columns['finished'][chosen]):.2f} |"
                     f" {np.mean(columns['off_track'][chosen]):.2f} |"
                     f" {progress.sum() / (length.sum() * control_timestep):.2f} | {rate:.0f} |")
    return "\n".join(lines)


def main():
    from pgmj.tasks.race import Race
    from pgmj.training.run_files import read_metrics

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a race run's folder (its metrics.csv)")
    parser.add_argument("--bins", type=int, default=10)
    args = parser.parse_args()
    if args.bins < 1:
        raise SystemExit(f"--bins must be a positive integer, got {args.bins}")
    try:
        columns = {name: read_metrics(args.run, name) for name in
                   ("length", "wall_time", "progress", "laps", "finished", "off_track")}
    except (OSError, ValueError) as error:
        raise SystemExit(f"{args.run}: {error}") from None
    if not len(columns["length"]):
        raise SystemExit(f"{args.run} holds no episodes")
    print(curve_table(columns, args.bins, Race.control_timestep))


if __name__ == "__main__":
    main()
