"""``pgmj study``: the comparison study, end to end, written up as ``OUT/report.md``.

    pgmj study [--quick] [--seeds N] [--comparison-seeds M] [--backend local|ray] [--ray-address ADDR] [--workers W]
               [--tracks DIR] --out reports/NAME

| section     | what it does                                                                      |
|-------------|-----------------------------------------------------------------------------------|
| training    | REINFORCE, A2C, PPO and the linear baseline on the cart-pole and the car, discrete and continuous, and the seed's three agents as written on balance_v0, over N seeds (`PLAN`; M on MuJoCo's and Gym's paper cart-poles); the race policies' seeds of `ppo:race` in each race world (`plan.race_jobs`) |
| validation  | ``pgmj validate cartpole``, ``car`` and ``video``, their tables and plots          |
| videos      | the best policy of each system exported to ``OUT/videos/``                        |
| analogy     | both models linearised through MuJoCo beside the analytic ones; the same impulse  |
| zero-shot   | cart-pole policies on the lane through both views and the flipped control; the controls |
| race-transfer | cart-pole policies steering the race on held-out tracks, the pure pursuit's throttle; the references |
| race-selection | each race run's policy chosen among its kept checkpoints on the train tracks (`pgmj.study.race_cross.select`) |
| race        | the MuJoCo car's race policies (seeds of pgmj's `ppo:race`, trained in the training section on the train tracks) beside the racing-line baseline and the controls on the held-out tracks and the `--tracks` maps: laps finished, lap / floor (`pgmj.study.race_policies`) |
| race-videos | one lap of the best race policy and of the baseline on a test track, filmed and drawn on the map |
| race-cross  | `ppo:race` trained on MuJoCo, the kinematic bicycle and the single track, each evaluated on all three (`pgmj.study.race_cross`) |
| race-finetune | cart-pole PPO policies fine-tuned on the race against training from scratch, through the race's cart-pole view |
| transfer    | fine-tuning against training from scratch on the lane                              |

Everything lands under ``OUT``: ``runs/`` (one `pgmj.training.loop` run folder per (task,
agent, seed)), ``sections/`` (each finished section's results as JSON), the
figures and ``report.md``. Started again with the same ``OUT``, the study
resumes: finished runs and sections are not redone. A failing run is reported
in the table and the others go on. The command exits 1 when any validation
check fails a goal (the report is written all the same).
"""

import dataclasses
import json
import os
from pathlib import Path

from pgmj.study.plan import (CONTINUOUS_AGENTS, DISCRETE_AGENTS, FULL, GYM_CARTPOLE, PAPER_AGENTS,  # noqa: F401
                             PLAN, QUICK,
                             QUICK_LEFT_OUT, TRANSFER_AGENTS, TRANSFER_SOURCE, TRANSFER_TARGET, Budget, run_folder,
                             training_jobs, transfer_jobs)
from pgmj.training.pool import BACKENDS


def add_arguments(parser):
    parser.add_argument("--quick", action="store_true", help="a small budget: 3 seeds, the quick plan and caps (README: its measured duration)")
    parser.add_argument("--seeds", type=int, help="seeds per (task, agent) (default: 3 quick, 10 full)")
    parser.add_argument("--comparison-seeds", type=int,
                        help="seeds per agent on MuJoCo's and Gym's paper cart-poles, one look (default, full: the"
                             " sequential design's looks at 50, 100, 200 and 400 while an agent's verdict is open,"
                             " plan.COMPARISON_DESIGN; with --seeds, that number)")
    parser.add_argument("--backend", choices=BACKENDS, default="local")
    parser.add_argument("--ray-address", help="an existing Ray cluster (default: RAY_ADDRESS, else a local Ray)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                        help="parallel runs (local processes, or CPUs of a local Ray instance)")
    parser.add_argument("--videos", help="folder for the exported videos (default: OUT/videos, linked from the report)")
    parser.add_argument("--out", required=True, help="the study's folder, e.g. reports/quick")
    parser.add_argument("--tensorboard", metavar="DIR", help="every run's metrics as TensorBoard scalars under DIR")
    parser.add_argument("--tracks", metavar="DIR",
                        help="every *.csv in DIR (f1tenth_racetracks centreline format) joins the race evaluation of"
                             " every driver, judged apart from the generated held-out tracks")


def run(args) -> int:
    from pgmj.study import study

    budget = QUICK if args.quick else FULL
    seeds = budget.seeds if args.seeds is None else args.seeds
    if seeds <= 0:
        raise ValueError(f"--seeds must be a positive integer, got {seeds}")
    if args.comparison_seeds is not None and args.comparison_seeds <= 0:
        raise ValueError(f"--comparison-seeds must be a positive integer, got {args.comparison_seeds}")
    if args.comparison_seeds is not None or args.seeds is not None:  # --seeds alone sets every task's seeds
        budget = dataclasses.replace(budget, comparison_seeds=args.comparison_seeds)
    if args.workers <= 0:
        raise ValueError(f"--workers must be a positive integer, got {args.workers}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"--out {str(out)!r} exists and is not a folder")
    videos = out / "videos" if args.videos is None else Path(args.videos)
    maps = ()
    if args.tracks is not None:  # checked now: a bad folder or map stops the study before any section runs
        from pgmj.study.race_policies import map_tracks

        maps = map_tracks(args.tracks)
    if args.tensorboard is not None:
        from pgmj.training.tensorboard_scalars import check_available

        check_available()
    report = study.run_study(out, budget, seeds, args.backend, args.workers, args.ray_address, videos,
                             quick=args.quick, tensorboard=args.tensorboard, maps=maps)
    print(f"wrote {report}")
    failed = study.failed_checks(json.loads((out / "sections" / "validation.json").read_text()))
    if failed:
        print(f"validation FAILED: {', '.join(failed)} (see the report's validation section)")
    return 1 if failed else 0
