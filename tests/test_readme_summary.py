"""The README's "What it measured" is a summary of the committed study: every figure it quotes is in
reports/full/report.md, and every link it gives points at a section there."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REPORT = ROOT / "reports" / "full" / "report.md"
NUMBER = re.compile(r"(?<![\w.])[-+−]?\d+(?:\.\d+)?(?:e[-+−]?\d+)?(?!\w)(?!\.\d)")


def summary() -> str:
    text = (ROOT / "README.md").read_text()
    start = text.index("## What it measured")
    end = text.index("\n## ", start + 1)
    return text[start:end]


def figures(text: str) -> list[str]:
    """The numbers a reader sees: link targets and inline code (commands, paths) left out."""
    text = re.sub(r"\]\([^)]*\)", "]", text)
    text = re.sub(r"`[^`]*`", "", text)
    text = text.replace("## What it measured", "")
    return [n.lstrip("+").replace("−", "-") for n in NUMBER.findall(text)]


def anchor(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    slug = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return slug.replace(" ", "-")


def test_every_figure_in_the_readme_summary_is_in_the_committed_report():
    report = REPORT.read_text()
    body = report.replace("−", "-")
    quoted = figures(summary())
    assert quoted, "the summary quotes no figure"
    missing = [n for n in quoted if not re.search(rf"(?<![\d.]){re.escape(n.lstrip('-'))}(?![\d])", body)]
    assert not missing, f"figures in the README's summary that reports/full/report.md lacks: {missing}"


def test_every_summary_link_points_at_a_section_of_the_report():
    report = REPORT.read_text()
    anchors = {anchor(line.lstrip("#")) for line in report.splitlines() if line.startswith("#")}
    links = re.findall(r"\]\((reports/full/report\.md)(#[^)]*)?\)", summary())
    assert links, "the summary links to no section of the report"
    assert sum(bool(fragment) for _, fragment in links) >= 6, "each finding's line links to its section"
    for _, fragment in links:  # a bare link is the report itself
        assert not fragment or fragment[1:] in anchors, f"no section {fragment!r} in reports/full/report.md"


def test_the_report_says_what_made_it():
    first = REPORT.read_text().split("\n")[2]
    assert first.startswith("Made by `pgmj study") and "from commit " in first and "Wall time" in first


def test_figures_are_read_as_a_reader_sees_them():
    assert figures("a median 135.5 [120, 150] (`pgmj study --seeds 10`), see [it](x.md#a-1)") == ["135.5", "120", "150"]
    assert figures("within 2.4e-8 m of F1TENTH's 8.") == ["2.4e-8", "8"]
    assert anchor("The paper's claims") == "the-papers-claims"
    assert anchor("MuJoCo against Gym's Euler") == "mujoco-against-gyms-euler"


def test_the_readme_summary_is_the_committed_reports_own_copied_not_written():
    from pgmj.study import summary as study_summary

    expected = study_summary.readme_block(REPORT.read_text(), "reports/full/report.md")
    assert summary().strip() == expected.strip(), ("README.md's 'What it measured' is not reports/full's summary: "
                                                   "run `python -m pgmj.study.summary reports/full`")


def test_the_readme_block_is_the_reports_summary_with_its_links_into_the_report(tmp_path):
    from pgmj.study import summary as study_summary

    report = ("# pgmj study\n\nMade by `pgmj study --out X` from commit abc. Wall time 1.0 min.\n\n## Summary\n\n"
              "- **[The transfer](#the-transfer).** 3/10 seeds.\n\n## Findings\n\n### The transfer\n\ntext\n")
    block = study_summary.readme_block(report, "reports/x/report.md")
    assert block.startswith("## What it measured\n") and "Wall time 1.0 min." in block
    assert "- **[The transfer](reports/x/report.md#the-transfer).** 3/10 seeds." in block
    readme = tmp_path / "README.md"
    readme.write_text("# pgmj\n\n## What it measured\n\nold, by hand\n\n## The tasks\n\nkept\n")
    (tmp_path / "reports" / "x").mkdir(parents=True)
    (tmp_path / "reports" / "x" / "report.md").write_text(report)
    study_summary.write_readme(readme, tmp_path / "reports" / "x" / "report.md")
    text = readme.read_text()
    assert "old, by hand" not in text and "3/10 seeds." in text and text.endswith("## The tasks\n\nkept\n")


def test_the_readme_block_of_a_summary_table_points_its_figures_and_links_into_the_report():
    from pgmj.study import summary as study_summary

    report = ("# pgmj study\n\nMade by `pgmj study --out X` from commit abc. Wall time 1.0 min.\n\n## Summary\n\n"
              "| question | verdict | figure | section |\n|---|---|---|---|\n"
              "| Same? | 4 of 7 decided | [forest.png](forest.png) | [MuJoCo](#mujoco) |\n\n## Findings\n\ntext\n")
    block = study_summary.readme_block(report, "reports/x/report.md")
    assert "| Same? | 4 of 7 decided | [forest.png](reports/x/forest.png) | [MuJoCo](reports/x/report.md#mujoco) |" in block
