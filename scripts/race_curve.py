"""The race's learning curve from scripts/cleanrl_ppo.py's ``--curve`` CSV: its training episodes binned by step.

    python scripts/race_curve.py race.csv [--bins 10]

Per bin of global steps: the episodes that ended in it, their mean progress along the centreline (m), the
share that finished at least one lap and both (the race's default two) laps, the share that left the track,
and the mean speed along the centreline (progress over the episode's time, at the race's 50 Hz).
"""

import argparse
import csv

import numpy as np


def curve_table(rows, bins: int, control_timestep: float) -> str:
    """A markdown table of `rows` (the CSV's dicts) in `bins` equal spans of global step."""
    steps = np.array([int(row["global_step"]) for row in rows])
    edges = np.linspace(0, steps.max(), bins + 1)
    lines = ["| steps | episodes | progress (m) | ≥ 1 lap | 2 laps | off track | speed (m/s) |",
             "|---|---|---|---|---|---|---|"]
    for low, high in zip(edges[:-1], edges[1:]):
        chosen = [row for row, step in zip(rows, steps) if low < step <= high or (low == 0 and step == 0)]
        if not chosen:
            continue
        progress = np.array([float(row["progress_m"]) for row in chosen])
        laps = np.array([int(row["laps"]) for row in chosen])
        off = np.array([row["off_track"] == "True" for row in chosen])
        length = np.array([int(row["length"]) for row in chosen])
        lines.append(f"| {low / 1e3:.0f}k–{high / 1e3:.0f}k | {len(chosen)} | {progress.mean():.1f} |"
                     f" {np.mean(laps >= 1):.2f} | {np.mean(laps >= 2):.2f} | {off.mean():.2f} |"
                     f" {progress.sum() / (length.sum() * control_timestep):.2f} |")
    return "\n".join(lines)


def main():
    from pgmj.tasks.race import Race

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("curve", help="the CSV of cleanrl_ppo.py --curve")
    parser.add_argument("--bins", type=int, default=10)
    args = parser.parse_args()
    if args.bins < 1:
        raise SystemExit(f"--bins must be a positive integer, got {args.bins}")
    with open(args.curve) as file:
        rows = list(csv.DictReader(file))
    if not rows:
        raise SystemExit(f"{args.curve} holds no episodes")
    print(curve_table(rows, args.bins, Race.control_timestep))


if __name__ == "__main__":
    main()
