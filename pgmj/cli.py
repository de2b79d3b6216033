"""The ``pgmj`` command line: ``pgmj tasks | train | compare | video | validate | study | analogy``.

Each command lives in its own module, which provides ``add_arguments(parser)``
and ``run(args) -> int``. Bad input (ValueError, pgmj's own errors) and every
fault of the operating system (OSError: no permission, a full disk, a folder
where a file belongs, ...) are printed as one sentence, naming the path and
what to do, with exit status 2; set PGMJ_DEBUG=1 to see the traceback instead. Process-wide handlers are
installed here and nowhere else: SIGTERM becomes KeyboardInterrupt while a command
whose module sets ``SIGTERM_INTERRUPTS`` runs (``pgmj video``).
"""

import argparse
import contextlib
import errno
import importlib
import os
import signal
import sys

# (command, module, one-line help)
COMMANDS = (
    ("tasks", "pgmj.tasks.rollout", "roll out every task with a random policy and print a table"),
    ("train", "pgmj.training.train_command", "train one agent on one task (or a Gymnasium id)"),
    ("compare", "pgmj.training.compare", "train several agents over several seeds and compare episodes-to-solve"),
    ("video", "pgmj.video", "export a video of a policy headless (MP4 or GIF)"),
    ("race", "pgmj.race_command", "drive a classical driver or a trained policy on race tracks, beside each track's floor"),
    ("validate", "pgmj.checks", "check the MJCF models and the videos against the analytic references"),
    ("study", "pgmj.study", "run the whole comparison study and write a report"),
    ("doctor", "pgmj.doctor", "check this machine: the GL backend, what is missing, versions, torch threads, Ray"),
    ("analogy", "pgmj.analogy", "the pole's and the car's linearisations side by side, tables and impulse plot"),
)


POOL_COMMANDS = ("compare", "study")  # the commands that train in `pgmj.training.pool`'s local workers


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


DESCRIPTION = ("pgmj: policy-gradient agents (REINFORCE, actor-critic) on MuJoCo models of the cart-pole "
               "and the F1TENTH car, validated against the analytic equations they replace.")


def build_parser(argv=()) -> argparse.ArgumentParser:
    """The parser; only the chosen command's module is imported (torch is slow to import).

    With no command chosen (``pgmj --help``, a bad command), no command module is imported.
    """
    parser = _Parser(prog="pgmj", description=DESCRIPTION)
    from pgmj import __version__

    parser.add_argument("--version", action="version", version=f"pgmj {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    subparsers.required = True
    names = [name for name, _, _ in COMMANDS]
    chosen = next((arg for arg in argv if not arg.startswith("-")), None)
    if chosen in POOL_COMMANDS:  # its workers' server imports while this process imports the command
        from pgmj.training.pool import start_worker_server

        start_worker_server(argv)
    for name, module_name, help_text in COMMANDS:
        sub = subparsers.add_parser(name, help=help_text, description=help_text)
        if name != chosen:
            continue
        module = importlib.import_module(module_name)
        module.add_arguments(sub)
        sub.set_defaults(_run=module.run, _prog=sub.prog,
                         _sigterm_interrupts=getattr(module, "SIGTERM_INTERRUPTS", False))
    return parser


def _raise_keyboard_interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


@contextlib.contextmanager
def _sigterm_as_interrupt(enabled: bool):
    """While a command that asks for it runs (``SIGTERM_INTERRUPTS`` in its module), SIGTERM raises
    KeyboardInterrupt, so that it cleans up as after Ctrl-C (e.g. `pgmj.video` removes its partial file)."""
    previous = None
    if enabled:
        try:
            previous = signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)
        except ValueError:  # not the main thread: SIGTERM keeps its handler
            pass
    try:
        yield
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


# errno -> what to do, after "PATH: the fault"
OS_FAULT_ADVICE = {
    errno.EACCES: "give a path you may write to (e.g. another --out) or change its permissions",
    errno.EPERM: "give a path you may write to (e.g. another --out) or change its permissions",
    errno.EROFS: "give a path on a writable file system",
    errno.ENOSPC: "free some space and run the same command again (a training run resumes from its last checkpoint)",
    errno.EDQUOT: "free some space and run the same command again (a training run resumes from its last checkpoint)",
    errno.EISDIR: "remove that folder or give another path",
    errno.ENOTDIR: "a part of the path is a file, not a folder; give another path",
    errno.ENOENT: "check the path",
    errno.EEXIST: "remove it or give another path",
    errno.EFBIG: "the file would pass the size this process may write; raise the limit or write less",
}


def error_sentence(error: BaseException) -> str:
    """One line for a ValueError or an OSError: pgmj's own sentence as it is, an OS fault as
    'PATH: what happened; what to do'."""
    if not isinstance(error, OSError) or error.errno is None:
        return " ".join(str(error).split()) or type(error).__name__
    what = (error.strerror or os.strerror(error.errno)).rstrip(".").lower()
    advice = OS_FAULT_ADVICE.get(error.errno, "check the path and the disk, then run the command again")
    where = f"{error.filename}: " if error.filename is not None else ""
    return f"{where}{what}; {advice}"


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    try:
        with _sigterm_as_interrupt(args._sigterm_interrupts):
            return int(args._run(args) or 0)
    except (ValueError, OSError) as error:
        if os.environ.get("PGMJ_DEBUG"):
            raise
        print(f"{args._prog}: error: {error_sentence(error)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{args._prog}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
