"""The race's classical drivers, tuned on the TRAIN tracks only and measured.

``--driver centreline`` (the default): `pgmj.drivers.centreline.CentrelinePurePursuit` swept over its
speed-profile factor c and its look-ahead on the TRAIN tracks (one lap from rest each), the best pair then
driven two laps on every benchmark track.

``--driver racing-line``: `pgmj.drivers.racing_line.RacingLineFollower` swept over `RACING_LINE_GRID` (the rest
held at `RACING_LINE_HELD`) on the TRAIN tracks, two laps from `STARTS` starts that really differ (lateral
±0.3 m, heading ±0.1 rad) and the `STRESS_STARTS` (±0.45 m, ±0.15 rad); the score is the laps finished within
`GOAL` of the floor, then the mean ratio to it. The fourth round's result (the issue-29 car, 2 cores, 76 s):

    | grip | join_time | laps | laps within 1.25x the floor | mean lap / floor |
    | 0.85 | 0.5 | 108/108 | 108 | 1.216 |
    | 0.85 | 1.5 | 108/108 | 108 | 1.190 |
    | 0.9 | 0.5 | 108/108 | 108 | 1.184 |
    | 0.9 | 1.5 | 108/108 | 108 | 1.160 |   <- chosen: `pgmj.drivers.racing_line.TUNED`
    | 0.95 | 0.5 | 90/108 | 90 | 1.169 |
    | 0.95 | 1.5 | 88/108 | 88 | 1.150 |
 Prints two tables: the sweep (laps finished, mean lap time) and, per track, the lap
times and the lateral acceleration a_y: the centre of mass's acceleration normal to its velocity (the
one that the tyres' total friction bounds by μg; `pgmj validate car`'s measure,
`pgmj.checks.car_measure.lateral_acceleration`), its max and 95th percentile, in μg.

    PYTHONPATH=. python scripts/sweep_pure_pursuit.py [--world f1tenth:slip|f1tenth:rigid|bicycle:ks|bicycle:st] [--quick]
    PYTHONPATH=. python scripts/sweep_pure_pursuit.py --driver racing-line
"""

import argparse
import math

import numpy as np

C_VALUES = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)
# the fourth round, on the issue-29 car (it brakes at μg and is stable to its 12 m/s cap), its speed target off
# the line counting the angle the car moves at to it (`RacingLineFollower.act`): the speed limit raised from the old
# hinge's 10 m/s to the cap, the drive 0.8 μg, the speed loop's gain 10 /s and the margin held from the third
# round (grip 0.85-0.9 × speed gain 4-10 × join time 0.5-1.5 on the five starts: every setting 60/60 laps, 0.9,
# 10, 1.5 the fastest at a mean 1.152x; then grip 0.9-0.95 × margin 0.2-0.3: 0.95 or 0.2 m lost laps); the grip
# and the rejoining look-ahead swept with the stress starts. (The first two rounds, on the old car: grip 0.85-0.9
# × drive 0.5-0.6 × margin 0.25-0.3 × 9-10 m/s, then grip 0.85-0.87 × drive 0.5-0.6 × preview 0.1-0.25, chose
# 0.85, 0.6, 0.3 m, 10 m/s.)
RACING_LINE_HELD = {"speed_limit": 12.0, "drive_grip": 0.8, "speed_gain": 10.0, "margin": 0.3}
RACING_LINE_GRID = {"grip": (0.85, 0.9, 0.95), "join_time": (0.5, 1.5)}
GOAL = 1.25  # issue 31: a lap within 1.25x its floor
STARTS = 5  # the held-out evaluation's starts (`pgmj.tasks.race.EVALUATION_STARTS`), here on the train tracks
# and, on the train tracks too, the corners of a box 1.5x the held-out one (±0.45 m, ±0.15 rad): a margin of
# robustness the five starts alone did not measure (every setting of the third round lapped them all)
STRESS_STARTS = tuple((y, psi) for y in (0.45, -0.45) for psi in (0.15, -0.15))
LOOKAHEADS = (1.0, 1.5, 2.0, 3.0)


def drive(track, c, lookahead, world, laps, seed=0):
    """One episode of the pure pursuit: (lap times, |a_y| per step (m/s²), finished)."""
    from pgmj.drivers.centreline import CentrelinePurePursuit as PurePursuit
    from pgmj.tasks import load
    from pgmj.checks.car_measure import centre_of_mass_xy, lateral_acceleration

    domain, variant = world.split(":")
    kwargs = {"tyre": variant} if domain == "f1tenth" else {"model": variant}
    env = load(domain, "race", task_kwargs={"track": track, "laps": laps, "random": seed, **kwargs})
    policy = PurePursuit(lookahead=lookahead, c=c)
    timestep = env.reset()
    dt = env.task.control_timestep
    positions = [centre_of_mass_xy(env.physics)]
    while not timestep.last():
        timestep = env.step(policy.act(timestep.observation))
        positions.append(centre_of_mass_xy(env.physics))
    lateral = np.abs(lateral_acceleration(np.array(positions), dt))
    info = env.task.step_info()
    return info["lap_times"], lateral, info["laps"] >= laps


def sweep_racing_line():
    """The racing-line follower's grid on the train tracks: a table, and the chosen settings."""
    import itertools

    from pgmj.drivers.evaluate import race_rows
    from pgmj.tasks.race import TRAIN_TRACKS

    print(f"## Racing-line follower on the train tracks ({', '.join(TRAIN_TRACKS)}), {STARTS} starts and the {len(STRESS_STARTS)}"
          f" stress starts {STRESS_STARTS}, two laps;"
          f" held: {RACING_LINE_HELD}\n")
    print("| " + " | ".join(RACING_LINE_GRID) + f" | laps | laps within {GOAL}x the floor | mean lap / floor |")
    print("|" + "---|" * (len(RACING_LINE_GRID) + 3))
    best = None
    for values in itertools.product(*RACING_LINE_GRID.values()):
        settings = {**RACING_LINE_HELD, **dict(zip(RACING_LINE_GRID, values))}
        rows = race_rows("racing-line", TRAIN_TRACKS, (*range(STARTS), *STRESS_STARTS), settings=settings)
        laps = sum(row["laps"] for row in rows)
        ratios = [r for row in rows for r in row["ratios"]]
        mean = float(np.mean(ratios)) if ratios else math.inf
        within = sum(r <= GOAL for r in ratios)
        print("| " + " | ".join(f"{v:g}" for v in values) + f" | {laps}/{2 * len(rows)} | {within} | {mean:.3f} |",
              flush=True)
        if best is None or (-within, mean) < best[0]:
            best = ((-within, mean), settings)
    print(f"\nChosen (most laps within {GOAL}x the floor, then the lowest mean ratio): {best[1]}")


def main():
    from pgmj.reference.bicycle import G
    from pgmj.tasks.race import CAR, TRAIN_TRACKS

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--driver", default="centreline", choices=("centreline", "racing-line"))
    parser.add_argument("--world", default="f1tenth:slip",
                        choices=("f1tenth:slip", "f1tenth:rigid", "bicycle:ks", "bicycle:st"))
    parser.add_argument("--quick", action="store_true", help="three c values and two look-aheads")
    parser.add_argument("--c", nargs="+", type=float, help=f"the c values to sweep (default {C_VALUES})")
    parser.add_argument("--lookaheads", nargs="+", type=float, help=f"the look-aheads (m; default {LOOKAHEADS})")
    parser.add_argument("--chosen", nargs=2, type=float, metavar=("C", "LOOKAHEAD"),
                        help="skip the sweep: drive the benchmark with this pair (one a sweep chose)")
    args = parser.parse_args()
    if args.driver == "racing-line":
        sweep_racing_line()
        return
    c_values, lookaheads = ((0.3, 0.5, 0.7), (1.5, 2.0)) if args.quick else (C_VALUES, LOOKAHEADS)
    c_values, lookaheads = args.c or c_values, args.lookaheads or lookaheads
    mu_g = CAR.mu * G
    if args.chosen:
        benchmark(*args.chosen, args.world, mu_g)
        return
    print(f"## Sweep on the train tracks ({', '.join(TRAIN_TRACKS)}), world {args.world}: one lap from rest\n")
    print("| c | look-ahead (m) | laps finished | mean lap time (s), finished |")
    print("|---|---|---|---|")
    best = None
    for c in c_values:
        for lookahead in lookaheads:
            times = []
            for track in TRAIN_TRACKS:
                lap_times, _, finished = drive(track, c, lookahead, args.world, laps=1)
                if finished:
                    times.append(lap_times[0])
            mean = float(np.mean(times)) if times else math.inf
            print(f"| {c} | {lookahead} | {len(times)}/{len(TRAIN_TRACKS)} | {mean:.2f} |")
            score = (-len(times), mean)
            if best is None or score < best[0]:
                best = (score, c, lookahead)
    _, c, lookahead = best
    print(f"\nChosen: c = {c}, look-ahead {lookahead} m (most train tracks finished, then the fastest mean lap).\n")
    benchmark(c, lookahead, args.world, mu_g)


def benchmark(c, lookahead, world, mu_g):
    from pgmj.tasks.race import RACE_TRACKS, TEST_TRACKS, TRAIN_TRACKS

    print(f"## Every benchmark track, two laps from rest (c = {c}, look-ahead {lookahead} m, world {world})\n")
    print("| track | split | lap 1 (s) | lap 2, flying (s) | peak a_y / μg | 95th pct a_y / μg |")
    print("|---|---|---|---|---|---|")
    for track in RACE_TRACKS:
        lap_times, lateral, finished = drive(track, c, lookahead, world, laps=2)
        laps = [f"{t:.2f}" for t in lap_times] + ["off track"] * (2 - len(lap_times))
        split = "train" if track in TRAIN_TRACKS else "test" if track in TEST_TRACKS else "-"
        print(f"| {track} | {split} | {laps[0]} | {laps[1]} | {lateral.max() / mu_g:.2f} |"
              f" {np.percentile(lateral, 95) / mu_g:.2f} |")


if __name__ == "__main__":
    main()
