"""The race baseline, tuned and measured: `pgmj.scripted.PurePursuit` swept over its speed-profile factor c
and its look-ahead on the TRAIN tracks (one lap from rest each), the best pair then driven two laps on every
benchmark track. Prints two tables: the sweep (laps finished, mean lap time) and, per track, the lap
times and the peak lateral acceleration a_y = s·ψ̇ (max and 95th percentile of the steps, in μg).

    PYTHONPATH=. python scripts/sweep_pure_pursuit.py [--tyre slip|rigid] [--quick]
"""

import argparse
import math

import numpy as np

C_VALUES = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)
LOOKAHEADS = (1.0, 1.5, 2.0, 3.0)


def drive(track, c, lookahead, tyre, laps, seed=0):
    """One episode of the pure pursuit: (lap times, |a_y| per step (m/s²), finished)."""
    from pgmj.scripted import PurePursuit
    from pgmj.tasks import load

    env = load("f1tenth", "race", task_kwargs={"track": track, "laps": laps, "tyre": tyre, "random": seed})
    policy = PurePursuit(lookahead=lookahead, c=c)
    timestep = env.reset()
    lateral = []
    while not timestep.last():
        timestep = env.step(policy.act(timestep.observation))
        _, _, _, vx, vy, yaw_rate = env.physics.planar_state()
        lateral.append(abs(math.hypot(vx, vy) * yaw_rate))
    info = env.task.step_info()
    return info["lap_times"], np.array(lateral), info["laps"] >= laps


def main():
    from pgmj.reference.bicycle import G
    from pgmj.tasks.race import CAR, RACE_TRACKS, TEST_TRACKS, TRAIN_TRACKS

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tyre", default="slip", choices=("slip", "rigid"))
    parser.add_argument("--quick", action="store_true", help="three c values and two look-aheads")
    args = parser.parse_args()
    c_values, lookaheads = ((0.3, 0.5, 0.7), (1.5, 2.0)) if args.quick else (C_VALUES, LOOKAHEADS)
    mu_g = CAR.mu * G
    print(f"## Sweep on the train tracks ({', '.join(TRAIN_TRACKS)}), tyre {args.tyre}: one lap from rest\n")
    print("| c | look-ahead (m) | laps finished | mean lap time (s), finished |")
    print("|---|---|---|---|")
    best = None
    for c in c_values:
        for lookahead in lookaheads:
            times = []
            for track in TRAIN_TRACKS:
                lap_times, _, finished = drive(track, c, lookahead, args.tyre, laps=1)
                if finished:
                    times.append(lap_times[0])
            mean = float(np.mean(times)) if times else math.inf
            print(f"| {c} | {lookahead} | {len(times)}/{len(TRAIN_TRACKS)} | {mean:.2f} |")
            score = (-len(times), mean)
            if best is None or score < best[0]:
                best = (score, c, lookahead)
    _, c, lookahead = best
    print(f"\nChosen: c = {c}, look-ahead {lookahead} m (most train tracks finished, then the fastest mean lap).\n")
    print(f"## Every benchmark track, two laps from rest (c = {c}, look-ahead {lookahead} m, tyre {args.tyre})\n")
    print("| track | split | lap 1 (s) | lap 2, flying (s) | peak a_y / μg | 95th pct a_y / μg |")
    print("|---|---|---|---|---|---|")
    for track in RACE_TRACKS:
        lap_times, lateral, finished = drive(track, c, lookahead, args.tyre, laps=2)
        laps = [f"{t:.2f}" for t in lap_times] + ["off track"] * (2 - len(lap_times))
        split = "train" if track in TRAIN_TRACKS else "test" if track in TEST_TRACKS else "-"
        print(f"| {track} | {split} | {laps[0]} | {laps[1]} | {lateral.max() / mu_g:.2f} |"
              f" {np.percentile(lateral, 95) / mu_g:.2f} |")


if __name__ == "__main__":
    main()
