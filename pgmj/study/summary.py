"""The study's summary: a table at the top of the report, one row a finding (its question, its verdict, the
figure behind it, a link to it); and the README's "What it measured", which is that summary copied out of the
committed report, never written by hand.

    python -m pgmj.study.summary reports/full        # README.md's "What it measured" from reports/full/report.md

Each row is read from the findings' results (`pgmj.study.findings.Finding`), never from their text, and links
to the finding, which gives its table or figure; the sections after the findings give the rest.
tests/test_readme_summary.py holds the README to the committed report's summary.
"""

import re
import sys
from pathlib import Path

HEADING = "## Summary"
README_HEADING = "## What it measured"


def anchor(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def lines(found, more=()) -> list[str]:
    """The report's ``## Summary``: a table, one row a finding (`pgmj.study.findings.Finding`: its question,
    verdict, figure and heading), then `more` such rows (question, verdict, figure, heading), each linked."""
    rows = [(f.question, f.verdict, f.figure, f.title) for f in found] + list(more)
    table = ["| question | verdict | figure | section |", "|---|---|---|---|"]
    for question, verdict, figure, title in rows:
        shown = f"[{figure}]({figure})" if figure else "–"
        table.append(f"| {_cell(question)} | {_cell(verdict)} | {shown} | [{title}](#{anchor(title)}) |")
    return [HEADING, "", *table, ""]


def readme_block(report_text: str, report_link: str) -> str:
    """The README's "What it measured": the report's summary, its links pointing into `report_link`."""
    start = report_text.index(HEADING + "\n")
    end = report_text.index("\n## ", start + 1)
    first = report_text.splitlines()[2]  # "Made by `COMMAND` from commit ...; wall time ..."
    body = report_text[start + len(HEADING):end].strip()
    body = re.sub(r"\]\(#", f"]({report_link}#", body)
    folder = Path(report_link).parent.as_posix()
    body = re.sub(r"\]\((?![#/]|[a-z]+://|" + re.escape(report_link) + r")([^)]+)\)", rf"]({folder}/\1)", body)
    return (f"{README_HEADING}\n\nThe summary of the published study, [`{report_link}`]({report_link}), copied from its"
            f" first section by `python -m pgmj.study.summary {Path(report_link).parent}` (never edited by hand). "
            f"{first} Each line links to its section, which gives the CIs, the tests and the commands.\n\n{body}\n")


def write_readme(readme: Path, report: Path) -> None:
    """Replaces README's "What it measured" section with `readme_block` of `report` (atomically)."""
    from pgmj.training.files import atomic_write_text

    text = readme.read_text()
    start = text.index(README_HEADING + "\n")
    end = text.index("\n## ", start + 1) + 1
    link = report.resolve().relative_to(readme.resolve().parent).as_posix()
    atomic_write_text(readme, text[:start] + readme_block(report.read_text(), link) + "\n" + text[end:])


if __name__ == "__main__":
    folder = Path(sys.argv[1] if len(sys.argv) > 1 else "reports/full")
    write_readme(Path("README.md"), folder / "report.md")
    print(f"README.md: {README_HEADING!r} copied from {folder / 'report.md'}")
