"""MuJoCo against Gym, look by look: the verdicts of `plan.COMPARISON_DESIGN` read from ``OUT/seeds.csv``, and
the runner that trains the open agents' next seeds until every verdict has fallen or the looks run out.

The verdicts are a function of the seeds alone (`pgmj.training.equivalence.decide_sequentially`), so the runner,
which decides whom to train, and the report, which prints where each verdict fell, cannot disagree.
"""

from pgmj.study.plan import COMPARISON_TASKS, comparison_jobs


def arms(out, budget, seeds, agents) -> dict:
    """{agent: (MuJoCo's episodes to solve by seed, Gym's)} from OUT/seeds.csv (None: unsolved), every seed run."""
    from pgmj.study import seeds as seed_rows

    rows = seed_rows.read(out)
    return {agent: tuple([r["episodes_to_solve"] for r in seed_rows.select(rows, task, agent)]
                         for task in COMPARISON_TASKS) for agent in agents}


def verdicts(out, budget, seeds, agents=None) -> dict:
    """{agent: SequentialVerdict} of the comparison at this budget; {} where the plan has none."""
    from pgmj.training.equivalence import decide_sequentially

    design = budget.comparison_design(seeds)
    if design is None or design.looks[0] < 2:  # a rank test needs two seeds an arm
        return {}
    agents = budget.comparison_agents() if agents is None else agents
    found = {agent: pair for agent, pair in arms(out, budget, seeds, agents).items() if all(pair)}
    caps = [budget.episodes[task] for task in COMPARISON_TASKS]
    return decide_sequentially(found, *caps, design) if found else {}


def run_looks(out, budget, seeds, train, record) -> list[dict]:
    """After the first look's runs (the training section's): for each further look of the design, the agents whose
    verdict is open and who reached the last look get its new seeds on both cart-poles, trained by `train(jobs)`
    (-> results) and handed to `record(jobs, results)` (which rewrites seeds.csv); returns one row a look run."""
    design = budget.comparison_design(seeds)
    if design is None:
        return []
    looks = []
    for k in range(1, len(design.looks)):
        current = verdicts(out, budget, seeds)
        ready = [agent for agent, v in current.items() if v.open and v.seeds >= design.looks[k - 1]]
        if not ready:
            break
        jobs = comparison_jobs(out, budget, ready, design.looks[k - 1], design.looks[k])
        record(jobs, train(jobs))
        looks.append({"look": k + 1, "seeds": design.looks[k], "agents": ready})
    return looks


__all__ = ["arms", "run_looks", "verdicts"]
