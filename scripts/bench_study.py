"""Benchmark: `pgmj study`'s sections timed, and issue 14's four goals with their figures on this machine.

    python scripts/bench_study.py [--seeds 1] [--workers N] [--out runs/bench_study]   # a small plan
    python scripts/bench_study.py --quick [--seeds 3]                                  # the quick study
    python scripts/bench_study.py --full [--seeds 10]                                  # the full study

It runs the study (the small plan by default: the quick budget with `--seeds`
seeds, 1 unless given) with every section timed, then prints

1. the full study's wall time (measured only with ``--full``; goal ≤ 30 min at 10 seeds);
2. the quick study's wall time, seed count, the share of its training runs that
   reached their criterion and whether every (task, agent) has a solved seed
   (goal ≤ 10 min, ≥ 3 seeds, ≥ 80 %, every pair; measured on the plan that ran);
3. training throughput, seeds batched against seeds alone, every agent on
   ``cartpole/balance`` (`bench_throughput`; goal ≥ 3× each);
4. the car's ``lane`` task real-time factor (`bench_car.lane_seconds`; goal ≥ 100×).

It prints tables; it asserts nothing.
"""

import argparse
import shutil
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_car  # noqa: E402
import bench_throughput  # noqa: E402

from pgmj.study.plan import FULL, QUICK  # noqa: E402
from pgmj.study import study as study_module  # noqa: E402

SECTIONS = ("training_section", "analogy_section", "validation_section", "videos_section", "zero_shot_section",
            "transfer_section")


def timed_study(out: Path, budget, seeds: int, workers: int, quick: bool):
    """Runs the study in `out` with each section timed; (seconds per section, total, the training results)."""
    times, captured = {}, {}
    originals = {name: getattr(study_module, name) for name in SECTIONS}

    def timer(name, function):
        def wrapped(*args, **kwargs):
            start = time.perf_counter()
            result = function(*args, **kwargs)
            times[name.removesuffix("_section")] = times.get(name.removesuffix("_section"), 0) + \
                time.perf_counter() - start
            return result
        return wrapped

    run_jobs = study_module.pool.run_jobs

    def capture(jobs, *args, description="runs", **kwargs):
        results = run_jobs(jobs, *args, description=description, **kwargs)
        captured[description] = results
        return results

    for name, function in originals.items():
        setattr(study_module, name, timer(name, function))
    study_module.pool.run_jobs = capture
    start = time.perf_counter()
    try:
        study_module.run_study(out, budget, seeds, "local", workers, None, out / "videos", quick=quick)
    finally:
        for name, function in originals.items():
            setattr(study_module, name, function)
        study_module.pool.run_jobs = run_jobs
    return times, time.perf_counter() - start, captured.get("training", [])


def solved_share(results):
    """(solved runs, runs, the (task, agent) pairs without a solved seed)."""
    pairs, solved = {}, 0
    for result in results:
        if not result["ok"]:
            continue
        summary = result["summary"]
        key = (summary["task"], f"{summary['agent']}:{summary['preset']}")
        pairs[key] = pairs.get(key, False) or summary["solved"]
        solved += summary["solved"]
    return solved, len(results), sorted(k for k, v in pairs.items() if not v)


def lane_real_time_factor(steps=5000, repeats=3) -> float:
    from pgmj.tasks import f1tenth

    seconds = bench_car.best_of(repeats, lambda: bench_car.lane_seconds("lane", steps))
    return steps * f1tenth.LANE_CONTROL_TIMESTEP / seconds


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    plan = parser.add_mutually_exclusive_group()
    plan.add_argument("--quick", action="store_true", help="the quick study (default seeds: 3)")
    plan.add_argument("--full", action="store_true", help="the full study (default seeds: 10)")
    parser.add_argument("--seeds", type=int)
    parser.add_argument("--workers", type=int, default=None, help="default: the cores")
    parser.add_argument("--out", default="runs/bench_study")
    parser.add_argument("--throughput-episodes", type=int, default=200)
    parser.add_argument("--skip-study", action="store_true", help="goals 3 and 4 only")
    args = parser.parse_args(argv)
    import os

    workers = args.workers or os.cpu_count() or 1
    seeds = args.seeds or (10 if args.full else 3 if args.quick else 1)
    budget = FULL if args.full else QUICK
    label = "full" if args.full else "quick" if args.quick else f"small (quick budget, {seeds} seed)"
    out = Path(args.out) / ("full" if args.full else "quick" if args.quick else "small")

    times, total, training = {}, None, []
    if not args.skip_study:
        shutil.rmtree(out, ignore_errors=True)  # a benchmark times a fresh study, never a resumed one
        times, total, training = timed_study(out, budget, seeds, workers, quick=not args.full)
        print(f"\npgmj study, {label} plan, {seeds} seeds, {workers} workers: sections")
        print(f"| {'section':12} | {'seconds':>8} | {'share':>6} |")
        print(f"|{'-' * 14}|{'-' * 10}|{'-' * 8}|")
        for name, seconds in times.items():
            print(f"| {name:12} | {seconds:8.1f} | {100 * seconds / total:5.1f}% |")
        print(f"| {'total':12} | {total:8.1f} | {100.0:5.1f}% |")

    print("\nthroughput (goal 3): every agent on cartpole/balance, batched vs alone, one process")
    rows = bench_throughput.throughput_table(episodes=args.throughput_episodes, repeats=1)
    worst = min(rows, key=lambda r: r["ratio"])
    rtf = lane_real_time_factor()

    print("\nissue 14 goals on this machine")
    print(f"| {'goal':56} | {'figure':46} |")
    print(f"|{'-' * 58}|{'-' * 48}|")
    if args.full and total is not None:
        full = f"{total / 60:.1f} min at {seeds} seeds"
    else:
        full = "not measured (run with --full)"
    print(f"| {'1. full study, 10 seeds, <= 30 min':56} | {full:46} |")
    if total is not None and not args.full:
        solved, runs, unsolved = solved_share(training)
        quick = (f"{total / 60:.1f} min, {seeds} seeds, {solved}/{runs} solved "
                 f"({100 * solved / max(runs, 1):.0f}%), {len(unsolved)} pairs unsolved")
    else:
        quick = "not measured (run without --full)"
    print(f"| {'2. quick study <= 10 min, >= 3 seeds, >= 80% solved, all':56} | {quick:46} |")
    print(f"| {'3. training throughput >= 3x, every agent (worst shown)':56} | "
          f"{worst['agent'] + ' ' + format(worst['ratio'], '.2f') + 'x':46} |")
    print(f"| {'4. f1tenth/lane real-time factor >= 100x':56} | {format(rtf, '.0f') + 'x real time':46} |")
    if total is not None and not args.full:
        for task, agent in solved_share(training)[2]:
            print(f"   unsolved: {task} {agent}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
