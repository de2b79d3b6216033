"""Progress that suits where it goes: a tqdm bar on a terminal, one plain line every ≥ 10 s in a log.

tqdm redraws its bar into a file on every update, which made a quick study's
log 705 KB of carriage returns. `progress_bar` gives tqdm when stderr is a
terminal, and otherwise a `LogProgress`: the same ``update``, ``set_postfix``,
``close`` and context-manager interface, writing one line per run to stderr
at most every `LOG_INTERVAL` seconds, plus a last line when it closes:

    with progress_bar(total=500, desc="ppo cartpole/balance s0") as bar:
        for episode in ...:
            bar.update(1); bar.set_postfix(mean100=f"{m:.1f}")

The training loop's postfix (`progress_postfix`) shows the seeds solved and the last return.
"""

import sys
import time

LOG_INTERVAL = 10.0  # s between two lines of one run in a log


def stderr_is_terminal() -> bool:
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):  # a closed or replaced stream
        return False


class LogProgress:
    """tqdm's interface, for a log file: one line per run every ≥ `interval` s, and one at the end."""

    def __init__(self, total=None, initial=0, desc=None, unit="it", interval=LOG_INTERVAL, file=None,
                 clock=time.monotonic, **_):
        self.total, self.n, self.desc, self.unit = total, initial, desc or "progress", unit
        self.interval, self.file, self.clock = interval, file, clock
        self.postfix = ""
        self._start = self._last = clock()
        self._closed = False

    def _line(self) -> str:
        elapsed = self.clock() - self._start
        of = f"/{self.total}" if self.total else ""
        postfix = f" {self.postfix}" if self.postfix else ""
        return f"{self.desc}: {self.n}{of} {self.unit} in {elapsed:.0f} s{postfix}"

    def _write(self):
        print(self._line(), file=self.file or sys.stderr, flush=True)
        self._last = self.clock()

    def update(self, n=1):
        self.n += n
        if self.clock() - self._last >= self.interval:
            self._write()

    def set_postfix(self, ordered_dict=None, refresh=True, **values):
        del refresh  # tqdm's redraw flag: a log line is written on its own schedule
        values = {**(ordered_dict or {}), **values}
        self.postfix = " ".join(f"{key}={value}" for key, value in values.items())

    def set_description(self, desc):
        self.desc = desc

    def close(self):
        if not self._closed:
            self._closed = True
            self._write()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class _Silent(LogProgress):
    def _write(self):
        pass


def progress_bar(total=None, initial=0, desc=None, unit="it", disable=False, position=None, leave=None, **kwargs):
    """A tqdm bar on a terminal; a `LogProgress` otherwise; a silent one when `disable`."""
    if disable:
        return _Silent(total=total, initial=initial, desc=desc, unit=unit)
    if stderr_is_terminal():
        from tqdm import tqdm

        return tqdm(total=total, initial=initial, desc=desc, unit=unit, position=position,
                    leave=position is None if leave is None else leave, dynamic_ncols=True, **kwargs)
    return LogProgress(total=total, initial=initial, desc=desc, unit=unit)


def write(message: str):
    """A line that does not tear a terminal's bars (tqdm.write), or a plain line in a log."""
    if stderr_is_terminal():
        from tqdm import tqdm

        tqdm.write(message)
    else:
        print(message, flush=True)


def progress_postfix(runs, solved: int, total: int) -> dict:
    """The bar's postfix for training `runs` (each with ``rows`` and ``columns`` of its metrics): the seeds solved,
    and the last episode's return (the median over the seeds of a batch), with its laps on a race."""
    rows = [run.rows[-1] for run in runs if run.rows]
    postfix = {"solved": f"{solved}/{total}"}
    if not rows:
        return postfix
    column = list(runs[0].columns).index
    postfix["return"] = f"{sorted(row[1] for row in rows)[len(rows) // 2]:.1f}"
    if "laps" in runs[0].columns:
        postfix["laps"] = f"{sorted(row[column('laps')] for row in rows)[len(rows) // 2]:g}"
    return postfix
