"""``pgmj analogy``: the paper's analogy, measured, outside the study (`pgmj.study.analogy` does the work).

    pgmj analogy [--speed 2.0] [--out FOLDER]

Prints the linearisations of both MJCF models beside their analytic references
and what is similar and what is not. With ``--out`` it also writes
``FOLDER/analogy.md`` (the same text, headed by the command that produced it) and
``FOLDER/analogy-impulse.png`` (the same one-step impulse on the pole and the car),
each atomically.
"""

import math
from pathlib import Path

from pgmj.training.files import atomic_write_text

FIGURE = "analogy-impulse.png"
TEXT = "analogy.md"


def add_arguments(parser):
    parser.add_argument("--speed", type=float, default=2.0, help="the car's straight-line speed in m/s (default 2.0)")
    parser.add_argument("--out", default=None, metavar="FOLDER", help="write analogy.md and the impulse plot here")


def run(args) -> int:
    if not (math.isfinite(args.speed) and args.speed > 0):
        raise ValueError(f"--speed must be a positive number of m/s, got {args.speed}")
    out = None if args.out is None else Path(args.out)
    if out is not None and out.exists() and not out.is_dir():
        raise NotADirectoryError(f"--out {str(out)!r} exists and is not a folder")
    from pgmj.study import analogy

    measured = analogy.measure(speed=args.speed)
    text = analogy.format_analogy(measured)
    print(text)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        analogy.plot_impulse(measured, out / FIGURE)  # written atomically
        command = f"pgmj analogy --speed {args.speed:g} --out {out}"
        atomic_write_text(out / TEXT, f"# The analogy, measured\n\nProduced by `{command}`.\n\n{text}\n\n"
                                      f"![impulse responses]({FIGURE})\n")
        print(f"\nwrote {out / TEXT} and {out / FIGURE}")
    return 0
