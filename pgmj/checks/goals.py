"""Goals that a check declares and enforces: one table per check, read by the CLI, the report and the tests.

A check module defines ``GOALS``, a tuple of `Goal`, and measures a dict of figures keyed
by each goal's ``key``. `judge` turns the figures into `Verdict` rows; `format_verdicts`
prints them as a Markdown table with PASS or FAIL; `exit_status` is 0 only when every
goal passed (a goal with no figure, or a NaN figure, fails):

    GOALS = (Goal("max_dtheta", "max |Δθ| of MuJoCo vs RK4 at 1e-4 s", "<=", 1e-6, "rad"),)
    verdicts = judge(GOALS, {"max_dtheta": 3.0e-7})
    print(format_verdicts(verdicts)); sys.exit(exit_status(verdicts))

Whoever runs a check in-process (the study) collects its verdicts with `recording`,
without the check knowing: every `judge` inside the block adds its verdicts to the list, and
every figure it was given, a goal's or not, to the list's ``figures`` (so a reader takes a
check's returned numbers, never its printed text).
`from_json` turns the stored dicts back into verdicts for `format_verdicts`.
"""

import contextlib
import dataclasses
import math

SENSES = ("<=", ">=", "==")


@dataclasses.dataclass(frozen=True)
class Goal:
    key: str  # the figure's name in the measured dict
    description: str  # what is measured, in words
    sense: str  # "<=", ">=" or "=="
    limit: float
    unit: str = ""

    def __post_init__(self):
        if self.sense not in SENSES:
            raise ValueError(f"goal {self.key!r}: sense must be one of {SENSES}, got {self.sense!r}")

    def holds(self, measured) -> bool:
        if measured is None:
            return False
        measured = float(measured)
        if not math.isfinite(measured):
            return False
        if self.sense == "<=":
            return measured <= self.limit
        if self.sense == ">=":
            return measured >= self.limit
        return measured == self.limit

    @property
    def criterion(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        return f"{self.sense} {self.limit:g}{unit}"


@dataclasses.dataclass(frozen=True)
class Verdict:
    goal: Goal
    measured: float | None

    @property
    def passed(self) -> bool:
        return self.goal.holds(self.measured)

    @property
    def word(self) -> str:
        return "PASS" if self.passed else "FAIL"


def judge(goals, measured: dict) -> list[Verdict]:
    """One verdict per goal, in the goals' order; a goal whose figure is missing fails."""
    keys = [goal.key for goal in goals]
    if len(set(keys)) != len(keys):
        raise ValueError(f"goal keys must be unique: {keys}")
    verdicts = [Verdict(goal, measured.get(goal.key)) for goal in goals]
    for recorded in _RECORDERS:
        recorded.extend(verdicts)
        recorded.figures.update({key: None if value is None else float(value) for key, value in measured.items()})
    return verdicts


_RECORDERS = []  # the lists of the open `recording` blocks


class Recording(list):
    """The verdicts of a `recording` block, and in ``figures`` every figure its `judge` calls were given."""

    def __init__(self):
        super().__init__()
        self.figures = {}


@contextlib.contextmanager
def recording():
    """``with recording() as verdicts:`` collects the verdicts (and ``verdicts.figures``) of every `judge`
    called inside the block."""
    verdicts = Recording()
    _RECORDERS.append(verdicts)
    try:
        yield verdicts
    finally:
        _RECORDERS.remove(verdicts)


def _figure(value) -> str:
    if value is None:
        return "not measured"
    value = float(value)
    if not math.isfinite(value):
        return str(value)
    return f"{value:.4g}"


def format_verdicts(verdicts, title: str | None = None) -> str:
    """A Markdown table: goal, measured, criterion, PASS/FAIL; then a one-line summary."""
    lines = [f"{title}", ""] if title else []
    lines += ["| goal | measured | criterion | verdict |", "|---|---|---|---|"]
    for v in verdicts:
        unit = f" {v.goal.unit}" if v.goal.unit and v.measured is not None else ""
        description = v.goal.description.replace("|", "\\|")  # a bar would end the cell
        lines.append(f"| {description} | {_figure(v.measured)}{unit} | {v.goal.criterion} | {v.word} |")
    failed = sum(not v.passed for v in verdicts)
    lines += ["", f"{len(verdicts) - failed} of {len(verdicts)} goals PASS" + (f", {failed} FAIL" if failed else "")]
    return "\n".join(lines)


def exit_status(verdicts) -> int:
    """0 when every goal passed, 1 otherwise (and 1 for an empty list: a check with no goal is no check)."""
    verdicts = list(verdicts)
    return 0 if verdicts and all(v.passed for v in verdicts) else 1


def to_json(verdicts) -> list[dict]:
    """The verdicts as plain dicts, for summary files and the study report."""
    return [{"key": v.goal.key, "description": v.goal.description, "sense": v.goal.sense,
             "limit": v.goal.limit, "unit": v.goal.unit,
             "measured": None if v.measured is None else float(v.measured), "passed": v.passed}
            for v in verdicts]


def from_json(rows) -> list[Verdict]:
    """`to_json`'s dicts back as verdicts (the goal rebuilt from the stored key, sense, limit and unit)."""
    return [Verdict(Goal(row["key"], row["description"], row["sense"], float(row["limit"]), row.get("unit", "")),
                    row["measured"]) for row in rows]
