"""The study: the analogy's numbers, the transfer mapping, the runners, and a whole tiny study with resume."""

import dataclasses
import importlib
import importlib.util
import json
import math
import os
import re
from pathlib import Path

import numpy as np
import pytest

from pgmj.study import PLAN, Budget, analogy, report, study, transfer
from pgmj.study import summary as study_summary
from pgmj.training import pool as runner
from pgmj.tasks import cartpole, f1tenth, load
from pgmj.training.config import TrainConfig
from pgmj.checks import CHECKS
from pgmj.checks.goals import Goal

TINY = Budget(seeds=1,
              episodes={"cartpole/balance_v0": 4, "gym:CartPole-v0": 4, "cartpole/balance": 3, "cartpole/balance_continuous": 3,
                        "f1tenth/lane": 2, "f1tenth/lane_continuous": 2},
              transfer_episodes=2, evaluation_episodes=1,
              validation_args={"cartpole": ["--starts", "3", "--episodes", "5"],
                               "car": ["--quick", "--fuzz-steps", "50"],
                               "video": ["--width", "320", "--height", "240", "--seconds", "0.5"]},
              video_seconds=0.3, race_episodes=3, race_tracks=1, race_starts=1,
              # two worlds' race runs, each policy kept at episodes 2 and 3 (the selection's choice), one fine-tuning
              race_checkpoint_every=2, race_worlds=("mujoco", "ks"), race_finetune_seeds=1, race_finetune_episodes=2,
              race_finetune_every=1,
              # a tiny sequential MuJoCo–Gym design: a look at 2 seeds an arm, then 3 for the agents still open
              comparison_seeds=2, comparison_looks=(2, 3))


@pytest.fixture(scope="module")
def measured():
    result = analogy.measure()
    print("\n" + analogy.format_analogy(result))
    return result


def test_mujoco_pole_linearisation_matches_gyms_equations(measured):
    # Measured: max abs error 1.6e-5 in A, 1.5e-6 in B, 6.6e-9 relative in the unstable eigenvalue.
    np.testing.assert_allclose(measured.pole_a_mujoco, measured.pole_a_gym, atol=1.6e-4)
    np.testing.assert_allclose(measured.pole_b_mujoco, measured.pole_b_gym, atol=1.5e-5)
    unstable = max(measured.pole_eig_mujoco.real)
    assert unstable == pytest.approx(max(measured.pole_eig_gym.real), rel=1e-7)
    # Independently, by hand: θ̈ = g θ / D about upright, D = l (4/3 − m_p / (m_c + m_p)), so λ = √(g / D).
    c = cartpole.GYM
    assert unstable == pytest.approx(math.sqrt(c.gravity / (c.length * (4 / 3 - c.masspole / (c.masscart + c.masspole)))),
                                     rel=1e-7)


def test_car_lane_dynamics_are_marginal_and_match_the_bicycle_drift(measured):
    assert np.all(np.abs(measured.car_eig_lane_mujoco.real) < 0.05)
    assert max(z.real for z in measured.car_eig_full_mujoco) < 0.05  # nothing unstable in the full state
    # e_y integrates e_ψ at the speed: A[0, 1] = v·τ, as the kinematic bicycle says
    assert measured.car_a2_mujoco[0, 1] == pytest.approx(measured.car_a2_bicycle[0, 1], rel=0.02)
    assert measured.car_b2_mujoco[1, 0] > 0  # left steer raises the heading error, as in the bicycle


def test_same_impulse_pole_falls_car_heading_holds(measured):
    t, theta, psi, e_y = measured.impulse
    assert abs(theta[-1]) > cartpole.GYM.theta_threshold
    assert abs(psi[-1]) < 0.05 and abs(psi[-1] - psi[len(psi) // 2]) < 1e-3
    assert abs(e_y[-1]) > abs(e_y[len(e_y) // 2])


def test_cartpole_view_scales_the_lane_state_and_maps_force_to_steer():
    env = load("f1tenth", "lane_continuous", task_kwargs={"random": 0})
    view = transfer.CartPoleView(env)
    timestep = view.reset()
    lane_state = env.task.lane_state(env.physics)
    limits = np.array([cartpole.GYM.x_threshold / 0.4] * 2 + [cartpole.GYM.theta_threshold / 0.5] * 2)
    np.testing.assert_allclose(timestep.observation["state"], lane_state * limits, rtol=1e-9)
    assert view.action_spec().maximum == cartpole.GYM.force_mag
    assert view._steer_per_newton * cartpole.GYM.force_mag == pytest.approx(-f1tenth.CAR.steer_max)
    with pytest.raises(ValueError):
        view.step([11.0])


def test_a_stabilising_linear_cartpole_law_keeps_the_lane_through_the_view():
    class Linear:  # all gains positive: push +x (steer right) when any state is positive
        def act(self, observation, greedy=True):
            return int(np.dot([1.0, 1.5, 20.0, 3.0], observation) > 0)  # the flat (x, ẋ, θ, θ̇) view
    assert min(transfer.evaluate(Linear(), "f1tenth/lane", episodes=2, scale="identity")) == 500
    assert max(transfer.evaluate(Linear(), "f1tenth/lane", episodes=2, scale="flipped")) < 100  # the negative control


def test_controls_rules_and_counts():
    from pgmj.study import controls

    state = np.array([0.0, 0.0, 0.1, -2.0])
    assert controls.rule("sign(e_ψ)")(state) == 1 and controls.rule("sign(e_ψ + k·ė_ψ)", k=0.1)(state) == 0
    coin = controls.rule("random", seed=3)
    assert {coin(state) for _ in range(50)} == {0, 1}
    with pytest.raises(ValueError, match="unknown control"):
        controls.rule("bang")
    kept = controls.returns(controls.rule("sign(e_ψ + k·ė_ψ)", k=0.1), 2.0, 2, controls.EVALUATION_SEED)
    lost = controls.returns(controls.rule("constant left"), 2.0, 2, controls.EVALUATION_SEED)
    assert min(kept) == 500 and max(lost) < 100


def test_findings_statistics():
    from pgmj.study import findings
    from pgmj.training import stats

    a, b = np.array([100.0, 110, 120, 130, 140]), np.array([200.0, 210, 220, 230, 240])
    diff, low, high = stats.median_difference(a, b)
    assert diff == -100 and low <= -100 <= high < 0
    figures = {"slip.ks_limit": 0.14, "slip.servo_excess": 3.0, "rigid.ks_limit": 0.97}
    paragraph = " ".join(findings.kinematic_domain({"car": {"measured": figures, "output": "printed text is not read"}}).lines())
    assert "slip car at 0.14 μg" in paragraph and "rigid car at 0.97 μg" in paragraph
    assert "On the slip car it stops matching well below Polack's limit" in paragraph


def fake_seeds(out, arms):
    """OUT/seeds.csv holding `arms`: {(task, agent spec): episodes to solve per seed, None unsolved}, cap 1000."""
    from pgmj.study import seeds

    rows = []
    for (task, spec), values in arms.items():
        name, preset = seeds.agent_preset(spec)
        rows += [{"task": task, "agent": name, "preset": preset, "seed": k, "cap": 1000,
                  "episodes_to_solve": "" if v is None else v, "solved": int(v is not None), "greedy_return": "200.0"}
                 for k, v in enumerate(values)]
    return seeds.write(out, rows)


def test_mujoco_against_gym_gives_a_verdict_and_what_the_data_exclude(tmp_path):
    from pgmj.study import findings, seeds

    rng = np.random.default_rng(0)
    same = list(np.round(rng.normal(300, 10, 40)).astype(int))
    wide = list(np.round(rng.uniform(100, 900, 40)).astype(int))
    arms = {("cartpole/balance_v0", "ppo"): same[:20], ("gym:CartPole-v0", "ppo"): same[20:],
            ("cartpole/balance_v0", "reinforce"): [150, 160, 170, 180, 190, 200] * 3 + [150, 160],
            ("gym:CartPole-v0", "reinforce"): [400, 420, 440, 460, 480, None] * 3 + [400, 420],
            ("cartpole/balance_v0", "actor-critic:paper"): wide[:20], ("gym:CartPole-v0", "actor-critic:paper"): wide[20:],
            ("cartpole/balance_v0", "linear-reinforce:as-written"): [200, 500, None],
            ("gym:CartPole-v0", "linear-reinforce:as-written"): [300, 250, 700]}
    fake_seeds(tmp_path, arms)
    assert [r["episodes_to_solve"] for r in seeds.select(seeds.read(tmp_path), "gym:CartPole-v0", "reinforce")][-3] is None
    budget = dataclasses.replace(TINY, episodes={"cartpole/balance_v0": 1000, "gym:CartPole-v0": 1000},
                                 comparison_seeds=20)  # one look at 20 seeds an arm
    agents = ("ppo", "reinforce", "actor-critic:paper")
    finding = findings.mujoco_against_gym(tmp_path, budget, 20, agents, "cartpole/balance_v0", "gym:CartPole-v0")
    text = "\n".join(finding.lines())
    print(text)
    assert "| `ppo` | **equivalent** | 1 (20) |" in text and "beyond ±" in text
    assert "| `reinforce` | **different** | 1 (20) |" in text and "MuJoCo faster by" in text
    assert "| `actor-critic:paper` | **inconclusive** | – (20) |" in text
    assert finding.verdict.startswith("2 of 3 decided: equivalent `ppo` (look 1); different `reinforce` (look 1)")
    assert finding.results["ppo"] == {"verdict": "equivalent", "look": 1, "seeds": 20, "margin": finding.results["ppo"]["margin"]}
    assert (tmp_path / findings.FOREST).is_file() and finding.figure == findings.FOREST
    design = "\n".join(findings.design_table(tmp_path, budget, 20, agents, "gym:CartPole-v0"))
    assert "seeds an arm for 10%" in design and "| `ppo` | 20 |" in design
    claims = findings.paper_claims(tmp_path, budget, 20, "cartpole/balance_v0", "gym:CartPole-v0")
    row = next(line for line in claims.table if "linear-reinforce:as-written" in line and "gym:CartPole-v0" in line)
    assert "| [250, 700] (50% coverage, 3 seeds) | inside |" in row, row  # ≈500 lies inside


def test_the_forest_plot_the_heat_maps_and_the_lap_times_draw(tmp_path):
    from pgmj.rendering import figures

    rows = [("ppo", [("look 1 (50 seeds)", -4.0, -30.0, 20.0), ("look 2 (100 seeds)", -2.0, -12.0, 8.0)]),
            ("reinforce", [("look 1 (50 seeds)", 120.0, 60.0, math.inf)])]
    images = {"forest": figures.forest(rows, {"ppo": 25.0, "reinforce": 30.0}, "shifts", "episodes"),
              "heat": figures.heat_maps([("ppo", ["MuJoCo", "KS"], ["MuJoCo", "KS"], [[1.0, 0.5], [math.nan, 0.0]],
                                          [["2/2", "1/2"], ["", "0/2"]])], "kept"),
              "laps": figures.lap_times(["a", "b"], {"PPO": [8.2, None], "pure pursuit": [9.0, 9.5]}, [7.0, 7.5], "lap 1"),
              "map": figures.laps_on_track(np.stack([np.cos(np.linspace(0, 6.28, 50)), np.sin(np.linspace(0, 6.28, 50))], 1),
                                           0.2, {"lap 1": np.zeros((5, 2))}, "track"),
              "counts": figures.counts_beside_controls([("2 m/s", [("ppo limits", 3, 5, 0.2, 0.9, False),
                                                                    ("sign(e_ψ)", 0, 5, 0.0, 0.4, True)])], "kept")}
    for name, figure in images.items():
        data = figures.png(figure)
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000, name


def test_a_checks_own_headings_stay_inside_its_output():
    check = {"status": 0, "output": "## Tyre: slip\n\nsome table\n", "error": None, "seconds": 1.0, "argv": [],
             "verdicts": [{"key": "k", "description": "d", "sense": "<=", "limit": 1.0, "unit": "", "measured": 0.5,
                           "passed": True}]}
    lines = "\n".join(report._validation({"car": check})).splitlines()
    assert "## Tyre: slip" in lines and "## Tyre: slip" not in list(_outside_fences(lines))


def _outside_fences(lines):
    fenced = False
    for line in lines:
        if line.startswith("```"):
            fenced = not fenced
        elif not fenced:
            yield line


def test_numbers_read_as_numbers():
    from pgmj.study import findings

    assert [findings.number(v) for v in (-0.0001, 3.0, 2.25, -1e-9, None, math.inf, float("nan"))] == \
        ["0", "3", "2.2", "0", "–", "∞", "–"]
    assert report.unsigned_zeros("eigenvalues -0.000, +0.000, -0.001; x-0.0") == "eigenvalues 0.000, 0.000, -0.001; x-0.0"
    assert report.seed_ranges([0, 1, 2, 5, 7, 8]) == "0–2, 5, 7–8"


def test_verdict_reads_confidence_intervals():
    rows = [{"agent": "a", "start": "finetune", "first10": (400.0, 10.0), "last10": (450.0, 10.0)},
            {"agent": "a", "start": "scratch", "first10": (100.0, 10.0), "last10": (445.0, 10.0)}]
    from pgmj.study import findings

    text = findings.verdict(rows)
    assert "helps in the first 10" in text and "no significant difference by the last 10" in text
    assert "solve" not in text.split("last 10")[-1]  # a section cached without per-seed counts: no such sentence


def test_verdict_tests_the_episodes_to_solve_with_unsolved_seeds_above_the_cap():
    """Mann–Whitney on the episodes to solve, an unsolved seed ranked above the cap: sooner, later or neither."""
    from pgmj.study import findings

    def row(start, episodes):
        return {"agent": "a", "start": start, "first10": (300.0, 10.0), "last10": (450.0, 10.0), "cap": 200,
                "median_episodes_to_solve": "m", "episodes_per_seed": episodes}

    quick, slow = [100, 102, 104, 106, 108, 110, 112, 114], [150, 170, 190, None, None, None, None, None]
    assert "a: the fine-tuned seeds solve sooner" in findings.verdict([row("finetune", quick), row("scratch", slow)])
    text = findings.verdict([row("finetune", slow), row("scratch", quick)])
    assert "solve later" in text and "3/8 solved against 8/8 within 200" in text and "p < 0.001" in text
    same = findings.verdict([row("finetune", quick), row("scratch", quick[::-1])])
    assert "no significantly different episodes" in same and "p = 1.000" in same


def test_a_failing_run_is_reported_and_the_others_finish(tmp_path):
    blocker = tmp_path / "blocked"
    blocker.write_text("not a run folder")
    good = TrainConfig(task="cartpole/balance_v0", agent="linear-reinforce", episodes=2)
    results = runner.run_jobs([(good, blocker), (good, tmp_path / "good")], workers=1)
    assert not results[0]["ok"] and "FileExistsError" in results[0]["error"]
    assert results[1]["ok"] and results[1]["summary"]["episodes"] == 2


def checks_without_goals() -> set:
    """The checks whose module declares no GOALS yet; the report must call them FAIL, never passed."""
    return {name for name, _ in CHECKS if not hasattr(importlib.import_module(f"pgmj.checks.{name}"), "GOALS")}


def assert_every_check_passed(out):
    """What the end-to-end study test demands of the validation: every goal of every check PASS."""
    validation = json.loads((out / "sections" / "validation.json").read_text())
    text = (out / "report.md").read_text()
    assert set(validation) == {name for name, _ in CHECKS}
    for name, check in validation.items():
        if name in checks_without_goals():
            assert not report.check_passed(check)
            assert f"`pgmj validate {name}` | FAIL: this check declares no goals" in text
            continue
        failed = [v["description"] for v in check["verdicts"] if not v["passed"]]
        assert report.check_passed(check), f"validate {name}: status {check['status']}, failed goals {failed}"
        assert f"`pgmj validate {name}` | PASS: " in text
    assert "| FAIL |" not in text and "passed its checks" not in text


TABLE_ROW = re.compile(r"^\| (\S+) \| (\S+) \((\S+)\) \| (paper|gym) \| (.+?) \[(.+?), (.+?)\] \| (\d+)/(\d+) \|", re.M)


def assert_report_medians_are_the_seeds(out):
    """Every median episodes-to-solve in the report's training table, recomputed from OUT/seeds.csv."""
    from pgmj.study import seeds
    from pgmj.training import stats

    rows = seeds.plan_rows(seeds.read(out))  # the plan's runs: the transfers' and the cross's have rows too
    table = TABLE_ROW.findall((out / "report.md").read_text())
    assert rows and table
    for task, agent, preset, _, median, low, high, solved, n in table:
        mine = [r for r in rows if (r["task"], r["agent"], r["preset"]) == (task, agent, preset)]
        ci = stats.censored_median_ci([r["episodes_to_solve"] for r in mine], mine[0]["cap"])
        assert (str(ci.median), str(ci.low), str(ci.high), ci.solved, ci.n) == (median, low, high, int(solved), int(n)), \
            (task, agent, preset)


def test_the_published_reports_medians_are_its_seeds():
    out = Path(__file__).resolve().parents[1] / "reports" / "full"
    if not (out / "seeds.csv").is_file():
        pytest.skip("reports/full was made before the study wrote seeds.csv; its next re-run commits it")
    assert_report_medians_are_the_seeds(out)


def sentences(markdown: str):
    """The sentences of a Markdown part: its prose lines and its table cells (headings, figures and rules left out)."""
    for line in _outside_fences(markdown.splitlines()):
        if not line.strip() or line.startswith(("#", "![", "|---")):
            continue
        cells = line.strip().strip("|").split(" | ") if line.startswith("|") else [line]
        for cell in cells:
            yield from (s for s in re.split(r"(?<=[.!?])\s+(?=[A-Z`*\[(])", cell) if s.strip())


def assert_reads_like_a_paper(text):
    """The Summary a table linked to the findings; no sentence of the Summary or the Findings over 60 words; no
    repr, no signed zero; no heading but the report's own; one home a figure; one run-folder row a (task, agent)."""
    summary = text[text.index("## Summary"):text.index("## Findings")]
    findings_part = text[text.index("## Findings"):text.index("\n## ", text.index("## Findings") + 1)]
    rows = [line for line in summary.splitlines() if line.startswith("| ") and not line.startswith("| question")]
    assert summary.splitlines()[2] == "| question | verdict | figure | section |" and len(rows) >= 8, summary
    headings = {study_summary.anchor(line.lstrip("#")) for line in _outside_fences(text.splitlines())
                if line.startswith("#")}
    links = [re.search(r"\]\(#([^)]+)\) \|$", row).group(1) for row in rows]
    assert all(link in headings for link in links), links
    longest = max(sentences(summary + findings_part), key=lambda s: len(s.split()))
    print(f"the longest sentence of the Summary and Findings: {len(longest.split())} words")
    assert len(longest.split()) <= 60, longest
    assert not re.search(r"(?<![\w.])[-+−]0\.0+(?![\d.]*[1-9])(?![\d])", text) and "{'" not in text and "Budget(" not in text
    assert not any(line.startswith("## Tyre") for line in _outside_fences(text.splitlines()))
    embedded = re.findall(r"!\[[^]]*\]\(([^)]+\.png)\)", text)
    assert len(embedded) == len(set(embedded)), [f for f in embedded if embedded.count(f) > 1]
    runs = re.findall(r"^\| `(OUT/runs/[^`]+)/` \| ([^|]+) \|", text, re.M)
    assert runs and len(runs) == len({folder for folder, _ in runs}) and "seed0–" not in text


def test_tiny_study_writes_every_section_and_resumes_without_redoing_runs(tmp_path):
    out = tmp_path / "study"
    path = study.run_study(out, TINY, 1, "local", 2, None, out / "videos", quick=True)
    text = path.read_text()
    for heading in ("## Findings", "### The paper's claims", "### MuJoCo against Gym's Euler", "### The analogy",
                    "### The transfer", "### The kinematic model's domain", "### What would change a verdict",
                    "## Episodes to solve", "## The analogy, measured", "## Transfer from cart-pole to car",
                    "### Zero-shot", "### The controls", "(negative control)", "### Fine-tuning", "## Validation", "validate car", "validate video",
                    "## Videos of the best policies", "Machine:", "Versions:", "greedy return",
                    "### The race policies against the floor", "| PPO seed 0 | ", "| racing-line | "):
        assert heading in text, heading
    assert "FAILED" not in text and "nan" not in text.lower().replace("nanosecond", "")
    assert_every_check_passed(out)
    assert_report_medians_are_the_seeds(out)
    from pgmj.study import seeds as seeds_file

    race = [r for r in seeds_file.read(out) if r["task"] == "f1tenth/race" and r["run"].startswith("runs/race/")]
    assert [(r["agent"], r["preset"], r["world"], r["seed"]) for r in race] == [("ppo", "race", "mujoco", 0)]
    assert "seeds keeping the lane" in text
    # 4 episodes solve nothing: every verdict stays open at 2 seeds and is inconclusive at the last look, 3 seeds
    assert text.count("| **inconclusive** | – (3) |") == 7, text[text.index("### MuJoCo against Gym"):]
    assert "![MuJoCo against Gym's Euler](forest-mujoco-vs-gym.png)" in text and (out / "forest-mujoco-vs-gym.png").is_file()
    assert "| `OUT/runs/train/gym-CartPole-v0/ppo/` | 0–2 |" in text
    assert re.search(r"The kinematic bicycle's path error first passes 1 cm per metre on the slip car at [\d.]+ μg and"
                     r" on the rigid car at [\d.]+ μg", text)  # the check's returned figures, not its printed text
    assert "### Transfer to the race" in text and "| cart-pole policies, limits view |" in text
    assert "### The race policies against the floor" in text and "| PPO seed 0 (laps of 2) |" in text
    assert "| racing-line | 2/2 [34%, 100%] | 0 |" in text  # the baseline laps ginkgo from the first start
    # the race's cross matrix: each world's chosen policy (among episodes 2 and 3, on the train tracks) on each world
    assert "### Does replacing the equations change what PPO learns on the race?" in text
    assert "| trained on | on MuJoCo | on KS |" in text and "| KS | " in text
    assert re.search(r"^- MuJoCo seed 0: episode [23] \(2: \d+/12[^,]*, 3: \d+/12", text, re.M), text
    assert "### Fine-tuning on the race" in text and "| zero-shot | 1 | – | – |" in text
    # its training races finished of its first and last 2, and its kept policy 1 or 2
    assert re.search(r"^\| finetune \| 1 \| 0/1 \(> 2 \[> 2, > 2\] of 2\) \| [0-2] / [0-2] of 2 \| [12] \|", text, re.M)
    every = seeds_file.read(out)
    bicycle = [r for r in every if r["task"] == "bicycle/race"]
    assert [(r["world"], r["seed"], r["run"]) for r in bicycle] == [("bicycle:ks", 0, "runs/race/race-ks/ppo-race/seed0")]
    # every training run has its row: the transfers' and the cross matrix's too, each folder once
    kinds = {r["run"].split("/")[1] for r in every}
    assert kinds == {"train", "race", "finetune", "scratch", "race-finetune", "race-scratch"}, kinds  # no cross here
    assert len({r["run"] for r in every}) == len(every) == len(list(out.glob("runs/**/summary.json")))
    assert_reads_like_a_paper(text)
    # the best policies' two videos and the race's two films (the best PPO seed and the baseline, one lap on ginkgo)
    assert len(list((out / "videos").glob("*.mp4"))) == 4 and len(list((out / "videos").glob("*.gif"))) == 4
    assert text.count("its first seconds](videos/") == 4  # the GIFs inline in the report
    films = re.findall(r"^- \[(best PPO \(PPO seed 0\)|baseline): [^]]+\]\((videos/[^)]+\.mp4)\)", text, re.M)
    assert [label for label, _ in films] == ["best PPO (PPO seed 0)", "baseline"], text[text.index("### One lap"):]
    assert all((out / link).is_file() for _, link in films) and "![each lap over the track map](" in text
    # videos linked relative to the report, with the whole episode's length and return (even where the film is cut)
    links = re.findall(r"^- \[(f1tenth/lane|cartpole/balance): a (\d+)-step episode, return (\d+)\]\((videos/[^)]+)\)"
                       r" from `runs/[^`]+`: (?:the whole episode|its first \d+ steps)", text, re.M)
    assert len(links) == 2, text[text.index("## Videos"):]
    for _, length, total, link in links:
        assert (out / link).is_file() and int(length) >= int(total) > 0
    page = (out / "report.html").read_text()
    assert page.count("<video controls") == 4 and "<table>" in page
    metrics = sorted(out.glob("runs/**/metrics.csv"))
    comparison = sum(len(agents) for task, _, agents in PLAN if task in ("cartpole/balance_v0", "gym:CartPole-v0"))
    # the plan's runs, the comparison's 2 more seeds of each, the transfer pairs, the race policies
    assert len(metrics) == (sum(len(agents) for _, _, agents in PLAN) + 2 * comparison + 4
                            + TINY.race_seeds * len(TINY.race_worlds) + 2 * TINY.race_finetune_seeds)
    for folder in (m.parent for m in metrics):  # greedy evaluation after training and at each checkpoint
        summary = json.loads((folder / "summary.json").read_text())
        assert summary["evaluation"]["episodes"] == 20 and (folder / "evaluation.csv").is_file()
    # the first lines: the commit and command, and each section's time
    first = text.split("\n")[2]
    assert first.startswith("Made by `") and " from commit " in first and "by section: training " in first
    timings = json.loads((out / "sections" / "timings.json").read_text())
    assert set(timings) == {"training", "analogy", "validation", "videos", "zero-shot", "controls", "race-transfer",
                            "race-selection", "race", "race-videos", "race-cross", "race-finetune", "transfer"}
    stamps = {p: p.stat().st_mtime_ns for p in metrics}
    os.utime(path, ns=(0, 0))
    study.run_study(out, TINY, 1, "local", 1, None, out / "videos", quick=True)
    assert {p: p.stat().st_mtime_ns for p in metrics} == stamps  # finished runs were not redone
    assert path.stat().st_mtime_ns > 0
    # the resume keeps the first invocation's section times
    assert json.loads((out / "sections" / "timings.json").read_text()) == timings
    # a section whose cache is removed is computed, and timed, again; the others keep theirs
    (out / "sections" / "controls.json").unlink()
    stale = {**timings, "controls": {**timings["controls"], "seconds": -1.0, "date": "before"}}
    (out / "sections" / "timings.json").write_text(json.dumps(stale))
    study.run_study(out, TINY, 1, "local", 1, None, out / "videos", quick=True)
    again = json.loads((out / "sections" / "timings.json").read_text())
    assert again["controls"]["seconds"] >= 0.0 and again["controls"]["date"] != "before"
    assert {k: v for k, v in again.items() if k != "controls"} == {k: v for k, v in timings.items() if k != "controls"}


def test_a_failing_goal_fails_the_validation_and_the_end_to_end_assertion(tmp_path, monkeypatch):
    from pgmj.checks import cartpole as cartpole_check

    budget = dataclasses.replace(TINY, validation_args={"cartpole": TINY.validation_args["cartpole"]})
    impossible = Goal("max_abs_dx_gym_euler", "injected: Gym's Euler vs RK4 max abs(Δx) of exactly nothing", "<=", 0.0,
                      "m")
    monkeypatch.setattr(cartpole_check, "GOALS", (*cartpole_check.GOALS, impossible))
    validation = study.validation_section(tmp_path, budget)
    assert study.failed_checks(validation) == ["cartpole"] and validation["cartpole"]["status"] == 1
    assert [v["passed"] for v in validation["cartpole"]["verdicts"]] == [True, True, True, False]
    text = "\n".join(report._validation(validation))
    assert "| injected: Gym's Euler vs RK4 max abs(Δx) of exactly nothing |" in text and text.count("| FAIL |") == 1
    assert "`pgmj validate cartpole` | FAIL: 1 of 4 goals" in text
    (tmp_path / "sections").mkdir()
    every_check_as_cartpole = {name: validation["cartpole"] for name, _ in CHECKS}
    (tmp_path / "sections" / "validation.json").write_text(json.dumps(every_check_as_cartpole))
    (tmp_path / "report.md").write_text(text)
    with pytest.raises(AssertionError, match="failed goals"):
        assert_every_check_passed(tmp_path)
    monkeypatch.undo()
    assert study.failed_checks(study.validation_section(tmp_path, budget)) == []  # the real goals pass


def test_a_check_without_goals_or_that_crashes_never_passes():
    ran = {"status": 0, "output": "", "error": None, "seconds": 0.0, "argv": []}
    assert not report.check_passed({**ran, "verdicts": []})
    verdicts = [{"key": "k", "description": "d", "sense": "<=", "limit": 1.0, "unit": "", "measured": 0.5,
                 "passed": True}]
    assert report.check_passed({**ran, "verdicts": verdicts})
    assert not report.check_passed({**ran, "verdicts": verdicts, "status": 1})
    assert not report.check_passed({**ran, "verdicts": verdicts, "error": "RuntimeError: boom"})
    text = "\n".join(report._validation({"car": {**ran, "verdicts": []}}))
    assert "FAIL: this check declares no goals" in text and "passed" not in text.replace("PASS", "")


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray is not installed (pip install 'pgmj[ray]')")
def test_ray_backend_matches_local(tmp_path):
    import ray
    configs = [TrainConfig(task="cartpole/balance_v0", agent="actor-critic", seed=s, episodes=3) for s in (0, 1)]
    local = runner.run_jobs([(c, tmp_path / f"local{c.seed}") for c in configs], workers=1)
    os.environ.pop("RAY_ADDRESS", None)
    try:
        remote = runner.run_jobs([(c, tmp_path / f"ray{c.seed}") for c in configs], backend="ray", workers=2)
    finally:
        ray.shutdown()
    for a, b in zip(local, remote):
        assert a["ok"] and b["ok"]
        la = [line.split(",")[:5] for line in (tmp_path / os.path.basename(a["folder"]) / "metrics.csv").read_text().splitlines()]
        lb = [line.split(",")[:5] for line in (tmp_path / os.path.basename(b["folder"]) / "metrics.csv").read_text().splitlines()]
        assert la == lb


def test_unknown_backend_is_refused():
    with pytest.raises(ValueError, match="backend"):
        runner.run_jobs([], backend="slurm")


def test_budget_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        TINY.seeds = 3


def test_the_full_budget_trains_50_seeds_an_agent_on_the_mujoco_gym_comparison_and_10_elsewhere(monkeypatch, tmp_path):
    from collections import Counter

    from pgmj.cli import main

    from pgmj.study import plan

    jobs = Counter(config.task for config, _ in plan.training_jobs(Path("OUT"), plan.FULL, plan.FULL.seeds))
    for task, _, agents in plan.PLAN:
        assert jobs[task] == len(agents) * (50 if task in plan.COMPARISON_TASKS else 10), task
    assert plan.QUICK.seeds_for("cartpole/balance_v0", 3) == 3  # the quick study has no comparison
    budgets = []
    monkeypatch.setattr(study, "run_study", lambda out, budget, seeds, *a, **k: budgets.append((budget, seeds)) or 1 / 0)
    for argv, expected in ((["--seeds", "3"], (3, 3)), (["--comparison-seeds", "20"], (10, 20)),
                           (["--seeds", "4", "--comparison-seeds", "8"], (4, 8))):
        with pytest.raises(ZeroDivisionError):
            main(["study", "--out", str(tmp_path / "never-written"), *argv])
        budget, seeds = budgets.pop()
        assert (seeds, budget.seeds_for("gym:CartPole-v0", seeds)) == expected, argv
    assert main(["study", "--out", str(tmp_path / "never-written"), "--comparison-seeds", "0"]) == 2


def test_paper_figures_stand_beside_the_presets_they_describe():
    from pgmj.study import report

    agents = {"actor-critic": "paper", "linear-reinforce": "as-written"}
    for (task, agent, preset), text in report.PAPER_EPISODES.items():
        if "paper" in text:
            assert task in ("cartpole/balance_v0", "gym:CartPole-v0") and agents.get(agent) == preset, (task, agent, preset)
    lines = report._training({"rows": [dict(task="cartpole/balance_v0", agent="actor-critic", preset="tuned",
                                            criterion="paper", median_episodes_to_solve="263", median_ci_low="227",
                                            median_ci_high="292", solved=10, seeds=10, greedy_seeds=0,
                                            final_return=200.0, final_return_ci=0.0,
                                            median_wall_time_to_solve=5.0)],
                                "failures": [], "figures": {}})
    assert "190" not in lines[-2]  # A2C's row carries no paper figure


def test_the_reports_train_commands_make_the_studys_own_configs():
    import argparse
    import shlex
    from pathlib import Path

    from pgmj.study.plan import FULL, QUICK, training_jobs, transfer_jobs
    from pgmj.training import train_command

    for budget in (FULL, QUICK):
        jobs = training_jobs(Path("OUT"), budget, 2) + transfer_jobs(Path("OUT"), budget, 2, require_source=False)
        assert len(jobs) > 20
        for config, folder in jobs:
            words = shlex.split(report.train_command(config, folder))
            assert words[:2] == ["pgmj", "train"]
            parser = argparse.ArgumentParser()
            train_command.add_arguments(parser, config.agent)
            args = parser.parse_args(words[2:])
            assert train_command.config_from_args(args) == config and args.out == str(folder)


def test_fine_tuning_meets_scratch_on_the_declared_harder_setting():
    """Both starts of the transfer train on the lane at TRANSFER_SPEED through TRANSFER_VIEW's wrapper, and the
    report's heading says where (a section cached before the change says 2 m/s, limits)."""
    from pathlib import Path

    from pgmj.study import findings
    from pgmj.study.plan import FULL, TRANSFER_SPEED, TRANSFER_VIEW, transfer_jobs
    from pgmj.study.transfer import WRAPPERS

    jobs = transfer_jobs(Path("OUT"), FULL, 3, require_source=False)
    assert {folder.parent.parent.parent.name for _, folder in jobs} == {"finetune", "scratch"}
    assert TRANSFER_SPEED > 2.0
    for config, _ in jobs:
        assert config.task_kwargs == {"speed": TRANSFER_SPEED}
        assert config.env_wrapper == WRAPPERS[TRANSFER_VIEW]
    assert findings.finetune_setting({"speed": 4.0, "view": "identity"}) == \
        "the lane at 4 m/s, both on the identity view"
    assert findings.finetune_setting({}) == "the lane at 2 m/s, both on the limits view"


def test_the_summary_gives_fine_tuning_where_it_was_run():
    from pgmj.study import findings, summary

    def row(start, episodes, kept):
        return {"agent": "ppo", "start": start, "first10": (300.0, 10.0), "last10": (450.0, 10.0), "cap": 200,
                "median_episodes_to_solve": "m", "episodes_per_seed": episodes, "greedy_per_seed": kept}

    part = {"speed": 4.0, "view": "identity",
            "rows": [row("finetune", [100, 101, 102, 103], [500.0] * 4), row("scratch", [None] * 4, [500.0, 10.0, 9, 8])]}
    finding = findings.fine_tuning(part)
    assert finding.verdict == "`ppo` solves sooner" and "the lane at 4 m/s, both on the identity view" in finding.text
    assert finding.table[-1].endswith("| 4/4 seeds [51%, 100%], 1/4 seeds [5%, 70%] |")
    row_of_summary = summary.lines([finding])[-2]
    assert row_of_summary == ("| Does a cart-pole policy give the car's training a head start? | `ppo` solves sooner | – |"
                              " [Fine-tuning](#fine-tuning) |")
    assert findings.finetune_heading(part) == \
        "Fine-tuning against training from scratch (the lane at 4 m/s, both on the identity view)"
    assert findings.fine_tuning({"rows": [row("finetune", [100], [500.0])]}) is None


def test_lap_times_against_the_floor_and_the_laps_on_the_map_where_the_race_section_has_them(tmp_path):
    from pgmj.study import findings

    rows = [{"track": "ginkgo", "lap_times": [8.0, 7.0]}, {"track": "ginkgo", "lap_times": []}]
    part = {"tracks": ["ginkgo"], "floors": {"ginkgo": {"from_rest": 6.5, "flying": 5.9}},
            "policies": [{"name": "racing-line", "kind": "driver", "rows": rows},
                         {"name": "PPO seed 0", "kind": "ppo", "rows": rows}], "goal": {"best": "PPO seed 0"}}
    assert findings.lap_time_figure(None, tmp_path) is None and findings.track_map_figure(part, tmp_path) is None
    assert findings.lap_time_figure(part, tmp_path) == findings.LAP_TIMES and (tmp_path / findings.LAP_TIMES).is_file()
    part["paths"] = {"ginkgo": {"PPO": [[0.0, 0.0], [1.0, 0.5], [2.0, 1.5]]}}
    assert findings.track_map_figure(part, tmp_path) == findings.RACE_MAP and (tmp_path / findings.RACE_MAP).is_file()

def test_a_resume_that_trains_more_runs_adds_its_time_to_the_section(tmp_path, monkeypatch):
    from pgmj.study import provenance
    from pgmj.study.report import _provenance

    monkeypatch.setattr(provenance, "commit", lambda: "aaaa")
    timings = provenance.Timings(tmp_path)
    timings.record("training", 600.0)
    timings.record("training", 5.0)  # a resume that found every run finished: the record stays
    monkeypatch.setattr(provenance, "commit", lambda: "bbbb")
    provenance.Timings(tmp_path).add("training", 120.0)  # one that trained new runs: its share is added
    records = provenance.Timings(tmp_path).records
    assert records["training"]["seconds"] == 720.0 and records["training"]["commit"] == "aaaa"
    assert [m["seconds"] for m in records["training"]["more"]] == [120.0] and records["training"]["more"][0]["commit"] == "bbbb"
    (line, _) = _provenance({"commit": "bbbb", "command": records["training"]["command"], "timings": records})
    assert "Wall time 12.0 min in all, by section: training 12.0 min." in line
    assert "at commit aaaa" in line and "at commit bbbb" in line
