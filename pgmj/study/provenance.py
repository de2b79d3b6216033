"""Where a study's figures came from: the commit, the command and how long each section took.

Each section's time is recorded once, by the first invocation that finished
it, in ``OUT/sections/timings.json``; a resumed study keeps those records and
adds only the sections it finishes itself, so that the report's times are the
work's, not the resume's.
"""

import json
import shlex
import subprocess
import sys
import time
from pathlib import Path


def commit() -> str:
    """The git commit of this pgmj checkout, with " (with uncommitted changes)" when its tree is dirty;
    "unknown" outside a git checkout (an installed wheel)."""
    root = Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                              timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no",
                                "--", "pgmj", "models", "pyproject.toml"],
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head + (" (with uncommitted changes)" if dirty else "")


def command() -> str:
    """This process's command line, as a user would type it."""
    first = Path(sys.argv[0])
    ours = first.name == "pgmj" or first.resolve().parent == Path(__file__).resolve().parents[1]
    return " ".join(["pgmj" if ours else shlex.quote(sys.argv[0])] + [shlex.quote(a) for a in sys.argv[1:]])


def _stamped(seconds: float) -> dict:
    """A share of a section's time: its seconds, and the commit, command and date of the invocation that spent it."""
    return {"seconds": float(seconds), "commit": commit(), "command": command(),
            "date": time.strftime("%Y-%m-%d %H:%M:%S %Z")}


class Timings:
    """``OUT/sections/timings.json``: {section: {"seconds", "commit", "command", "date"}}: the invocation that did a
    section's work (a resume that reads its cache or its finished runs keeps that record; one that trains more of
    its runs adds its time, `add`)."""

    def __init__(self, out: Path):
        self.path = Path(out) / "sections" / "timings.json"
        self.records = json.loads(self.path.read_text()) if self.path.is_file() else {}

    def record(self, section: str, seconds: float, replace: bool = False):
        """Keeps `seconds` for `section` unless an earlier invocation already finished it and this one did not
        compute it again (`replace`)."""
        if section in self.records and not replace:
            return
        self.records[section] = _stamped(seconds)
        self._save()

    def add(self, section: str, seconds: float):
        """Adds `seconds` to `section`'s record (the first one made), for an invocation that did more of its work (a
        resume that trained runs its first invocation had not): the commit and time of each share in "more"."""
        if section not in self.records:
            return self.record(section, seconds)
        entry = self.records[section]
        entry["seconds"] = float(entry["seconds"]) + float(seconds)
        entry.setdefault("more", []).append(_stamped(seconds))
        self._save()

    def _save(self):
        from pgmj.training.files import atomic_write_text

        self.path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(self.path, json.dumps(self.records, indent=2) + "\n")

    def total_seconds(self) -> float:
        return sum(r["seconds"] for r in self.records.values())
