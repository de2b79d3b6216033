"""The study's summary: one line a finding, with its figure and verdict, at the top of the report; and the
README's "What it measured", which is that summary copied out of the committed report, never written by hand.

    python -m pgmj.study.summary reports/full        # README.md's "What it measured" from reports/full/report.md

Each line links to its finding's section of the report (`pgmj.study.findings`), which gives the CIs, the
tests and the commands; the lines are computed from the same parts and the same functions as the findings.
tests/test_readme_summary.py holds the README to the committed report's summary.
"""

import re
import sys
from pathlib import Path

from pgmj.study import findings, race_ppo, race_transfer
from pgmj.training import stats

HEADING = "## Summary"
README_HEADING = "## What it measured"


def anchor(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _bullet(title: str, text: str) -> str:
    return f"- **[{title}](#{anchor(title)}).** {text}"


def paper_claims(out, budget, seeds, mujoco_task, gym_task) -> str:
    parts = []
    for agent, claim, _ in findings.PAPER_CLAIMS:
        for task in (gym_task, mujoco_task):
            cap = budget.episodes[task]
            _, raw = findings.episodes(out, task, agent, budget.seeds_for(task, seeds), cap)
            values, censored = stats.at_cap(raw, cap)
            if len(values) < 2:
                continue
            ci, interval = stats.censored_median_ci(raw, cap), stats.prediction_interval(values, censored)
            where = "inside" if interval.contains(claim) else "outside"
            parts.append(f"`{agent}` on `{task}`: a median {ci.median} episodes [95% CI {ci.low}, {ci.high}],"
                         f" {findings.solved_text(raw)}; the paper's single run of ≈{claim} is {where} where one more"
                         f" run lands, {interval}")
    return "; ".join(parts) + "." if parts else "No run of the seed's agents finished."


def mujoco_against_gym(out, budget, seeds, agents, mujoco_task, gym_task) -> str:
    from pgmj.training import equivalence

    cap_m, cap_g = budget.episodes[mujoco_task], budget.episodes[gym_task]
    names, comparisons, sizes = [], [], []
    for agent in agents:
        _, ra = findings.episodes(out, mujoco_task, agent, budget.seeds_for(mujoco_task, seeds), cap_m)
        _, rb = findings.episodes(out, gym_task, agent, budget.seeds_for(gym_task, seeds), cap_g)
        if len(ra) >= 2 and len(rb) >= 2:
            names.append(agent)
            comparisons.append(equivalence.compare(ra, rb, cap_m, cap_g))
            sizes += [ra, rb]
    if not names:
        return "No agent has two or more seeds on both."
    decided = equivalence.decide(comparisons)
    arms = "–".join(map(str, sorted({len(raw) for raw in sizes})))
    return (f"{arms} seeds an arm, ±{100 * equivalence.EQUIVALENCE_MARGIN:.0f}% of Gym's median declared before the"
            " runs (TOST and Gehan's test, Holm across the agents): "
            + "; ".join(f"`{a}` **{c.verdict}**, {findings.excluded_text(c)}" for a, c in zip(names, decided)) + ".")


def analogy(part) -> str:
    if "lane_max_real" not in part:
        return "This study's analogy section predates the structured figures."
    text = (f"The pole has an unstable mode at {part['pole_unstable']:+.2f} 1/s; the car's lane errors are a double"
            f" integrator ({part['lane_eigenvalues']} 1/s).")
    return text + findings.closed_loop_finding(part.get("closed_loop"))


def transfer(zero_shot, controls) -> str:
    parts = []
    for row in zero_shot:
        if row["seeds"] and row["agent"] == "ppo" and row["source"] == "cartpole/balance":
            control = " (negative control)" if row["scale"] == findings.NEGATIVE_CONTROL else ""
            parts.append(f"{row['scale']}{control} at {row['speed']:g} m/s {findings.kept_text(row.get('per_seed'))}")
    best = {}
    for row in controls:
        if row["policy"] == "sign(e_ψ + k·ė_ψ)":
            best[row["speed"]] = f"{findings.control_name(row)} at {row['speed']:g} m/s {row['kept']}/{row['episodes']}"
    if not parts:
        return "No zero-shot evaluation finished."
    return ("Zero-shot, PPO from `cartpole/balance` keeps the lane (≥ 475 of 500) through " + "; ".join(parts)
            + (". One line of code: " + "; ".join(best.values()) + " episodes" if best else "") + ".")


def fine_tuning(part) -> str | None:
    """Each transfer agent's fine-tuned seeds against its scratch ones: the episodes to solve and the greedy lane."""
    sentences = []
    for agent, finetune, scratch in findings.finetune_pairs(part["rows"]):
        greedy = (f"; greedy, the lane kept by {findings.kept_text(finetune.get('greedy_per_seed'))} fine-tuned"
                  f" against {findings.kept_text(scratch.get('greedy_per_seed'))}")
        solving = findings.solving_sentence(agent, finetune, scratch, more=greedy)
        if solving:
            sentences.append(solving)
    return " ".join(sentences) or None


def kinematic_domain(validation) -> str:
    first = findings.kinematic_domain(validation)[2].split(". ")[0]
    return first if first.endswith(".") else first + "."


def validation(part) -> str:
    checks = [f"`{name}` {'PASS' if check['passed'] else 'FAIL'} ({sum(v['passed'] for v in check['verdicts'])}"
              f" of {len(check['verdicts'])} goals)" for name, check in part.items()]
    return "The checks against the references: " + "; ".join(checks) + "."


def lines(out, budget, seeds, parts, mujoco_task, gym_task, agents) -> list[str]:
    """The report's ``## Summary``: one bullet a finding, linked to its section."""
    bullets = []
    if gym_task in budget.episodes:
        bullets.append(_bullet("The paper's claims", paper_claims(out, budget, seeds, mujoco_task, gym_task)))
        bullets.append(_bullet("MuJoCo against Gym's Euler",
                               mujoco_against_gym(out, budget, seeds, agents, mujoco_task, gym_task)))
    bullets.append(_bullet("The analogy", analogy(parts["analogy"])))
    bullets.append(_bullet("The transfer", transfer(parts["zero-shot"], parts.get("controls", ()))))
    tuning = fine_tuning(parts["transfer"])
    if tuning:
        bullets.append(_bullet(findings.finetune_heading(parts["transfer"]), tuning))
    race = race_transfer.verdict(parts.get("race-transfer"))
    if race:
        bullets.append(_bullet("Transfer to the race", race[0]))
    ppo = race_ppo.verdict(parts.get("race"))
    if ppo:
        bullets.append(_bullet(race_ppo.TITLE, ppo[0]))
    from pgmj.study import cross

    matrix = cross.verdict(parts.get("cross"))
    if matrix:
        bullets.append(_bullet(cross.TITLE, matrix))
    bullets.append(_bullet("The kinematic model's domain", kinematic_domain(parts["validation"])))
    bullets.append(_bullet("Validation: the models against their references", validation(parts["validation"])))
    return [HEADING, "", *bullets, ""]


def readme_block(report_text: str, report_link: str) -> str:
    """The README's "What it measured": the report's summary, its links pointing into `report_link`."""
    start = report_text.index(HEADING + "\n")
    end = report_text.index("\n## ", start + 1)
    first = report_text.splitlines()[2]  # "Made by `COMMAND` from commit ...; wall time ..."
    body = report_text[start + len(HEADING):end].strip()
    body = re.sub(r"\]\(#", f"]({report_link}#", body)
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
