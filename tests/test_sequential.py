"""The group-sequential design (pgmj.training.sequential, equivalence.decide_sequentially): the boundaries against
published O'Brien–Fleming-type values, the α they spend checked by simulation, the whole procedure's type-I error
(Gehan's statistic at the looks, Holm across agents) simulated at a small scale, and verdicts that fall at a look."""

import math

import numpy as np
import pytest

from pgmj.training import equivalence, sequential
from pgmj.training.equivalence import SequentialDesign, common_cap_z, decide_sequentially

# Lan–DeMets O'Brien–Fleming-type spending, two-sided α = 0.05 (0.025 a side), equally spaced looks: gsDesign's
# sfLDOF (Jennison & Turnbull 2000, ch. 7; Lan & DeMets 1983). Our grid integration holds them to 1e-3.
KNOWN = {4: (4.3326, 2.9631, 2.3590, 2.0141), 5: (4.8769, 3.3569, 2.6803, 2.2898, 2.0310)}


@pytest.mark.parametrize("looks", list(KNOWN))
def test_obrien_fleming_boundaries_match_the_published_values(looks):
    fractions = tuple((k + 1) / looks for k in range(looks))
    found = sequential.boundaries(fractions, 0.05, 2)
    print("boundaries", [f"{c:.4f}" for c in found], "published", KNOWN[looks])
    assert np.allclose(found, KNOWN[looks], atol=1e-3)


def test_one_look_is_the_fixed_sample_test_and_bad_designs_are_refused():
    assert sequential.boundaries((1.0,), 0.05, 2)[0] == pytest.approx(1.959964, abs=1e-5)
    assert sequential.boundaries((1.0,), 0.05, 1)[0] == pytest.approx(1.644854, abs=1e-5)
    assert sequential.spent(1.0, 0.05) == pytest.approx(0.05) and sequential.spent(1.0, 0.05, "pocock") == pytest.approx(0.05)
    with pytest.raises(ValueError, match="increasing"):
        sequential.fractions_of((100, 50))
    with pytest.raises(ValueError, match="spending"):
        sequential.spent(0.5, 0.05, "haybittle")


@pytest.mark.parametrize("sides, alpha, spending", [(2, 0.05, "obrien-fleming"), (1, 0.05, "obrien-fleming"),
                                                    (2, 0.05 / 7, "obrien-fleming"), (2, 0.05, "pocock")])
def test_the_boundaries_spend_alpha_by_simulation_at_the_studys_looks(sides, alpha, spending):
    """At the study's looks (50, 100, 200, 400 seeds: t = 1/8, 1/4, 1/2, 1), Brownian motion crosses the
    boundaries with probability α, within 4 standard errors of 400 000 draws."""
    fractions = sequential.fractions_of((50, 100, 200, 400))
    bounds = sequential.boundaries(fractions, alpha, sides, spending)
    draws = 400_000
    found = sequential.crossing_probability(fractions, bounds, sides, draws=draws)
    se = math.sqrt(alpha * (1 - alpha) / draws)
    print(f"{spending} sides {sides} α {alpha:.4f}: boundaries {[round(c, 3) for c in bounds]}, crossed {found:.5f}")
    assert abs(found - alpha) < 4 * se


def _gehan_looks(rng, simulations, looks, shift):
    """Gehan's z (no censoring: the Mann–Whitney z) of an arm shifted by `shift` against one of the same law, at
    each look: an array (looks, simulations)."""
    n = looks[-1]
    a = rng.normal(300.0, 60.0, (simulations, n)) + shift
    b = rng.normal(300.0, 60.0, (simulations, n))
    none = np.zeros((simulations, n), dtype=bool)
    return np.array([common_cap_z(a[:, :k], none[:, :k], b[:, :k], none[:, :k], 10_000) for k in looks])


def test_the_sequential_holm_keeps_the_familywise_type_one_error_at_alpha():
    """Three agents, no difference between their arms, looks at 10, 20, 40 seeds: the share of simulated studies
    in which any agent is called different (Gehan two-sided, O'Brien–Fleming, Holm across the three) is at most α,
    within 3 standard errors of 4000 studies; a design looking at every look at the full α would exceed it."""
    rng = np.random.default_rng(1)
    looks, simulations, alpha = (10, 20, 40), 4000, 0.05
    fractions = sequential.fractions_of(looks)
    z = [_gehan_looks(rng, simulations, looks, 0.0) for _ in range(3)]
    any_rejected = 0
    naive = 0
    for s in range(simulations):
        statistics = [agent[:, s] for agent in z]
        any_rejected += any(r is not None for r in sequential.holm_at_looks(statistics, fractions, alpha, 2))
        naive += any(np.any(np.abs(agent[:, s]) >= 1.959964) for agent in z)
    rate, se = any_rejected / simulations, math.sqrt(alpha * (1 - alpha) / simulations)
    print(f"familywise type-I error {rate:.4f} (α {alpha}); unadjusted, every look at 1.96: {naive / simulations:.4f}")
    assert rate <= alpha + 3 * se and naive / simulations > alpha + 3 * se


def test_the_sequential_tost_keeps_its_type_one_error_at_the_margin():
    """One agent whose true shift is the margin itself (the equivalence null's edge): the TOST at O'Brien–Fleming
    boundaries over looks at 10, 20, 40 seeds calls it equivalent in at most α of 4000 studies (3 standard errors)."""
    rng = np.random.default_rng(2)
    looks, simulations, alpha, margin = (10, 20, 40), 4000, 0.05, 30.0
    design = SequentialDesign(looks)
    n = looks[-1]
    a = rng.normal(300.0 + margin, 60.0, (simulations, n))
    b = rng.normal(300.0, 60.0, (simulations, n))
    none = np.zeros((simulations, n), dtype=bool)
    rejected = np.zeros(simulations, dtype=bool)
    for k, m in enumerate(looks):
        low = common_cap_z(a[:, :m], none[:, :m], b[:, :m] - margin, none[:, :m], 10_000)  # H₀: a − b ≤ −margin
        high = -common_cap_z(a[:, :m], none[:, :m], b[:, :m] + margin, none[:, :m], 10_000)  # H₀: a − b ≥ +margin
        rejected |= np.minimum(low, high) >= design.boundary(k, alpha, 1)
    rate, se = rejected.mean(), math.sqrt(alpha * (1 - alpha) / simulations)
    print(f"TOST type-I error at the margin {rate:.4f} (α {alpha})")
    assert rate <= alpha + 3 * se


def test_verdicts_fall_at_a_look_and_open_agents_wait_for_their_seeds():
    rng = np.random.default_rng(3)
    design = SequentialDesign((20, 40))  # O'Brien–Fleming: at t = 1/2 and α/4, |z| ≥ 3.2 (at most 5.4 with 20 seeds)
    same = lambda n: [int(v) for v in np.round(rng.normal(300, 6, n))]
    wide = lambda n: [int(v) for v in np.round(rng.normal(300, 150, n).clip(50))]
    arms = {"far": ([150 + 2 * k for k in range(20)], [400 + 2 * k for k in range(20)]),  # falls at the first look
            "close": (same(40), same(40)),  # a spread of 2% of the median: equivalent once the seeds suffice
            "noisy": (wide(40), wide(40)),  # half the median's spread: 40 seeds decide nothing at ±10%
            "waiting": (wide(20), wide(20))}  # reached look 2 of 3: open
    verdicts = decide_sequentially(arms, 1000, 1000, design)
    for name, v in verdicts.items():
        print(name, v.verdict, v.look, v.seeds, [f"[{c.excluded_low:.0f}, {c.excluded_high:.0f}]" for c in v.looks])
    assert (verdicts["far"].verdict, verdicts["far"].look, verdicts["far"].seeds) == ("different", 1, 20)
    assert verdicts["close"].verdict == "equivalent" and verdicts["close"].look is not None
    assert verdicts["noisy"].verdict == "inconclusive" and len(verdicts["noisy"].looks) == 2
    assert verdicts["waiting"].open and verdicts["waiting"].seeds == 20
    assert verdicts["close"].margin == pytest.approx(0.1 * np.median(arms["close"][1][:20]))
    # a look's exclusion limits are repeated confidence limits: no narrower than the fixed-sample 90% ones
    fixed = equivalence.compare(arms["noisy"][0], arms["noisy"][1], 1000, 1000, margin=verdicts["noisy"].margin)
    last = verdicts["noisy"].looks[-1]
    assert last.excluded_low <= fixed.excluded_low and last.excluded_high >= fixed.excluded_high


def test_the_study_trains_more_seeds_only_for_the_agents_whose_verdict_is_open(tmp_path):
    """`pgmj.study.comparison.run_looks` on a budget with looks at 4 and 8 seeds: an agent decided at the first look
    gets no more seeds, an open one gets seeds 4–7 on both cart-poles, and the full budget declares 50/100/200/400."""
    import dataclasses

    from pgmj.study import comparison, plan, seeds

    budget = dataclasses.replace(plan.FULL, comparison_seeds=4, comparison_looks=(4, 8))
    assert plan.FULL.comparison_design(10).looks == (50, 100, 200, 400)
    assert plan.FULL.comparison_design(10).spending == "obrien-fleming" and plan.FULL.comparison_design(10).margin_fraction == 0.10
    assert dataclasses.replace(plan.FULL, comparison_seeds=20).comparison_design(10).looks == (20,)  # a fixed design
    assert plan.QUICK.comparison_design(3) is None  # the quick plan has no Gym cart-pole
    cap = budget.episodes["cartpole/balance_v0"]
    # every agent's arms as far apart as seeds go: at 4 seeds |z| ≤ 2.3, under the first look's boundary (t = 1/2,
    # α/7: 4.0), so every verdict is open; at 8 seeds |z| = 3.4 passes the last look's 2.7
    table = {agent: ([100, 101, 102, 103], [900, 901, 902, 903]) for agent in budget.comparison_agents()}

    def write():
        rows = []
        for agent, (mujoco, gym) in table.items():
            name, preset = seeds.agent_preset(agent)
            for task, values in zip(plan.COMPARISON_TASKS, (mujoco, gym)):
                rows += [{"task": task, "agent": name, "preset": preset, "seed": k, "cap": cap, "episodes_to_solve": v,
                          "solved": 1, "greedy_return": ""} for k, v in enumerate(values)]
        seeds.write(tmp_path, rows)

    write()
    trained = []

    def train(jobs):
        trained.extend(jobs)
        for config, _ in jobs:  # each new seed lands where its arm's others did
            agent = next(a for a in table if seeds.agent_preset(a) == (config.agent, config.preset))
            arm = table[agent][plan.COMPARISON_TASKS.index(config.task)]
            arm.append(arm[-1] + 1)
        return []

    looks = comparison.run_looks(tmp_path, budget, 10, train, lambda jobs, results: write())
    assert [look["look"] for look in looks] == [2] and set(looks[0]["agents"]) == set(budget.comparison_agents())
    assert sorted({config.seed for config, _ in trained}) == [4, 5, 6, 7]
    assert {config.task for config, _ in trained} == set(plan.COMPARISON_TASKS)
    final = comparison.verdicts(tmp_path, budget, 10)
    assert {v.verdict for v in final.values()} == {"different"} and {v.look for v in final.values()} == {2}
