"""``pgmj analogy``: the paper's analogy, measured, outside the study (`pgmj.study.analogy` does the work).

    pgmj analogy [--speed 2.0] [--out FOLDER] [--policies RUN ...] [--episodes 3]

Prints the linearisations of both MJCF models beside their analytic references
and what is similar and what is not. With ``--out`` it also writes
``FOLDER/analogy.md`` (the same text, headed by the command that produced it) and
``FOLDER/analogy-impulse.png`` (the same one-step impulse on the pole and the car),
each atomically. With ``--policies`` (run folders as `pgmj train` writes them, of ``cartpole/balance`` or
``cartpole/balance_continuous``) it adds the closed-loop check (`pgmj.study.closed_loop`): each policy linearised
at the origin closes the car's lane loop through each transfer view at 2, 3 and 4 m/s, beside its zero-shot
returns over ``--episodes`` episodes.
"""

import math
from pathlib import Path

from pgmj.training.files import atomic_write_text

FIGURE = "analogy-impulse.png"
TEXT = "analogy.md"


def add_arguments(parser):
    parser.add_argument("--speed", type=float, default=2.0, help="the car's straight-line speed in m/s (default 2.0)")
    parser.add_argument("--out", default=None, metavar="FOLDER", help="write analogy.md and the impulse plot here")
    parser.add_argument("--policies", nargs="+", default=(), metavar="RUN",
                        help="trained cart-pole run folders for the closed-loop check")
    parser.add_argument("--episodes", type=int, default=3, help="zero-shot episodes per policy, view and speed (default 3)")


def run(args) -> int:
    if not (math.isfinite(args.speed) and args.speed > 0):
        raise ValueError(f"--speed must be a positive number of m/s, got {args.speed}")
    out = None if args.out is None else Path(args.out)
    if out is not None and out.exists() and not out.is_dir():
        raise NotADirectoryError(f"--out {str(out)!r} exists and is not a folder")
    if args.episodes < 1:
        raise ValueError(f"--episodes must be at least 1, got {args.episodes}")
    missing = [folder for folder in args.policies if not Path(folder).exists()]
    if missing:
        raise FileNotFoundError(f"--policies: no run folder at {', '.join(missing)}")
    from pgmj.study import analogy

    measured = analogy.measure(speed=args.speed)
    text = analogy.format_analogy(measured)
    if args.policies:
        from pgmj.study import closed_loop

        rows = [row for folder in args.policies for row in closed_loop.check_policy(folder, str(folder), args.episodes)]
        text += "\n\n" + closed_loop.format_closed_loop(rows)
    print(text)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        analogy.plot_impulse(measured, out / FIGURE)  # written atomically
        command = f"pgmj analogy --speed {args.speed:g} --out {out}" + (
            f" --episodes {args.episodes} --policies {' '.join(map(str, args.policies))}" if args.policies else "")
        atomic_write_text(out / TEXT, f"# The analogy, measured\n\nProduced by `{command}`.\n\n{text}\n\n"
                                      f"![impulse responses]({FIGURE})\n")
        print(f"\nwrote {out / TEXT} and {out / FIGURE}")
    return 0
