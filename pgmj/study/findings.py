"""The report's findings: each a short paragraph with its figure, its CI and a verdict, drawn from the sections.

| finding              | from                                                   | verdict on                                   |
|----------------------|--------------------------------------------------------|----------------------------------------------|
| the paper's claims   | the seed's agents on MuJoCo's and Gym's CartPole-v0    | the paper's figure against the median's CI   |
| MuJoCo against Gym   | each agent's episodes-to-solve on both                 | the median difference's bootstrap CI and a Mann–Whitney U test |
| the analogy          | the analogy section (slip and rigid car)               | the pole's unstable mode against the car's modes |
| the transfer         | zero-shot, fine-tuned and scratch on the lane          | non-overlapping Student-t CIs                |
| the kinematic domain | ``pgmj validate car``                                  | where KS first errs by 1 cm/m, against Polack's 0.5 μg |
| what would change    | the seed counts, caps and tyres above                  | one sentence each                            |

An unsolved seed counts as its cap (it needed more), in the medians and in the
rank test: a difference that rests on censored seeds is a lower bound, and says so.
"""

import math
import re

import numpy as np

from pgmj.study.analogy import MARGINAL
from pgmj.training import stats

PAPER_CLAIMS = (("actor-critic:paper", 190, "its actor-critic (the Keras example run exactly)"),
                ("linear-reinforce:as-written", 500, "its Monte-Carlo REINFORCE listing, as written"))
DONE_RIGHT = (("actor-critic:paper", "actor-critic"), ("linear-reinforce:as-written", "linear-reinforce"),
              ("reinforce:paper", "reinforce"))
SIGNIFICANCE = 0.05
POLACK_LIMIT = 0.5  # μg: Polack et al.'s consistency limit of the kinematic bicycle


def _summaries(out, task, agent, seeds):
    import json

    from pgmj.study.plan import run_folder

    found = []
    for seed in range(seeds):
        path = run_folder(out, task, agent, seed) / "summary.json"
        if path.is_file():
            found.append(json.loads(path.read_text()))
    return found


def episodes(out, task, agent, seeds, cap):
    """Per-seed episodes to solve with an unsolved seed at `cap` (an array), and the same with None there."""
    raw = [s["episodes_to_solve"] if s["solved"] else None for s in _summaries(out, task, agent, seeds)]
    return np.array([cap if v is None else v for v in raw], dtype=float), raw


def median_difference(a, b, resamples=stats.BOOTSTRAP_RESAMPLES, seed=stats.BOOTSTRAP_SEED):
    """median(a) − median(b) with its percentile-bootstrap 95% CI (seeds resampled within each group)."""
    rng = np.random.default_rng(seed)
    da = np.median(a[rng.integers(len(a), size=(resamples, len(a)))], axis=1)
    db = np.median(b[rng.integers(len(b), size=(resamples, len(b)))], axis=1)
    low, high = np.quantile(da - db, [(1 - stats.CONFIDENCE) / 2, (1 + stats.CONFIDENCE) / 2])
    return float(np.median(a) - np.median(b)), float(low), float(high)


def rank_test(a, b) -> float:
    """Two-sided Mann–Whitney U p-value (ties, such as censored seeds, get mid-ranks)."""
    from scipy import stats as scipy_stats

    if len(a) < 2 or len(b) < 2 or (np.all(a == a[0]) and np.all(b == a[0])):
        return 1.0
    return float(scipy_stats.mannwhitneyu(a, b, alternative="two-sided").pvalue)


def _fmt(x):
    return f"{x:.0f}" if float(x) == int(x) else f"{x:.1f}"


def _mean(mean, half_width) -> str:
    """"m ± h", or "m (one seed)" where there is no interval."""
    if half_width is None or not math.isfinite(half_width):
        return f"{mean:.1f} (no CI: one seed)"
    return f"{mean:.1f} ± {half_width:.1f}"


def _solved(raw) -> str:
    return f"{sum(v is not None for v in raw)}/{len(raw)} solved"


def _median_text(raw, cap):
    return f"{stats.censored_median_ci(raw, cap)}, {_solved(raw)}"


def paper_claims(out, budget, seeds, mujoco_task, gym_task):
    lines = ["### The paper's claims", ""]
    sentences = []
    for agent, claim, what in PAPER_CLAIMS:
        parts = []
        for task in (gym_task, mujoco_task):
            cap = budget.episodes[task]
            _, raw = episodes(out, task, agent, seeds, cap)
            if not raw:
                continue
            ci = stats.censored_median_ci(raw, cap)
            if ci.low.value > claim:
                verdict = "slower than it"
            elif ci.low.censored:
                verdict = f"no verdict: the cap of {cap} episodes is below the paper's figure"
            elif ci.high.censored or claim <= ci.high.value:
                verdict = "consistent with it"
            else:
                verdict = "faster than it"
            parts.append(f"on `{task}` a median {ci.median} episodes [95% CI {ci.low}, {ci.high}],"
                         f" {_solved(raw)}: {verdict}")
        if parts:
            sentences.append(f"The paper reports ≈{claim} episodes for {what} (`{agent}`); " + "; ".join(parts) + ".")
    right = []
    for as_written, done_right in DONE_RIGHT:
        task = mujoco_task
        cap = budget.episodes[task]
        a, ra = episodes(out, task, done_right, seeds, cap)
        b, rb = episodes(out, task, as_written, seeds, cap)
        if len(a) and len(b):
            diff, low, high = median_difference(a, b)
            right.append(f"`{done_right}` against `{as_written}` on `{task}`: {_fmt(diff)} episodes"
                         f" [{_fmt(low)}, {_fmt(high)}] ({_solved(ra)} against {_solved(rb)})")
    if right:
        sentences.append("Done right (median difference, bootstrap 95% CI, unsolved seeds at the cap): "
                         + "; ".join(right) + ".")
    return lines + [" ".join(sentences) or "No run of the seed's agents finished.", ""]


def mujoco_against_gym(out, budget, seeds, agents, mujoco_task, gym_task):
    lines = ["### MuJoCo against Gym's Euler", "",
             f"Episodes to solve under the paper's criterion, `{mujoco_task}` minus `{gym_task}` (MuJoCo's exact"
             " RK4 physics against Gym's 0.02 s Euler step): median difference with its bootstrap 95% CI, and a"
             " two-sided Mann–Whitney U test; unsolved seeds count as the cap.", "",
             "| agent | MuJoCo: median [CI], solved | Gym: median [CI], solved | difference [95% CI] | p | verdict |",
             "|---|---|---|---|---|---|"]
    significant = []
    for agent in agents:
        cap_m, cap_g = budget.episodes[mujoco_task], budget.episodes[gym_task]
        a, ra = episodes(out, mujoco_task, agent, seeds, cap_m)
        b, rb = episodes(out, gym_task, agent, seeds, cap_g)
        if not (len(a) and len(b)):
            continue
        diff, low, high = median_difference(a, b)
        p = rank_test(a, b)
        sig = p < SIGNIFICANCE and (low > 0 or high < 0)
        censored = None in ra or None in rb
        verdict = ("significant" if sig else "not significant") + (" (censored seeds: a bound)" if censored else "")
        if sig:
            significant.append(agent)
        lines.append(f"| {agent} | {_median_text(ra, cap_m)} | {_median_text(rb, cap_g)} |"
                     f" {_fmt(diff)} [{_fmt(low)}, {_fmt(high)}] | {p:.3f} | {verdict} |")
    lines += ["", ("The exact physics changes episodes-to-solve significantly for " + ", ".join(f"`{a}`" for a in significant)
                   + "; for the other agents the difference is within what the seeds can resolve.") if significant else
              "For no agent does the exact physics change episodes-to-solve significantly: the differences are"
              " within what the seeds can resolve.", ""]
    return lines


def analogy(part):
    lines = ["### The analogy", ""]
    if "lane_max_real" not in part:
        return lines + ["(This study's analogy section predates the structured figures; see its section.)", ""]
    slip, rigid = part["slip_modes"], part["rigid_modes"]
    text = (f"The pole has an unstable mode at {part['pole_unstable']:+.2f} 1/s (a tilt doubles every"
            f" {part['pole_doubling_ms']:.0f} ms); the car's lane errors (e_y, e_ψ) have none: their eigenvalues are"
            f" {part['lane_eigenvalues']} 1/s, a double integrator. With tyres that slip, the car gains yaw and"
            f" sideslip modes, and both are stable and fast: {slip} 1/s on the slip car"
            f" (the single-track model: {part['single_track_modes']}); on the rigid car they are faster than a"
            f" control step resolves ({rigid} 1/s: algebraic, as in the kinematic bicycle)."
            f" Heading and course differ by the rear sideslip β_r = {part['beta_slip_deg']:+.3f}° on the slip car"
            f" at the lane's typical curvature (a_y {part['typical_ay']:.2f} m/s²), {part['beta_rigid_deg']:+.3f}°"
            " on the rigid car. ")
    marginal = abs(part["lane_max_real"]) < MARGINAL and part["slip_max_real"] < 0
    if part["pole_unstable"] > 0 and marginal:
        text += ("Verdict: the analogy holds for the sign structure and the observation layout, not for the"
                 " dynamics: the pole's angle must be caught before it falls, while the car's heading stays where"
                 " it is put, on either tyre.")
    else:
        text += (f"Verdict: the measured modes do not fit that reading (pole {part['pole_unstable']:+.2f} 1/s,"
                 f" lane {part['lane_max_real']:+.3f} 1/s, slip modes up to {part['slip_max_real']:+.2f} 1/s);"
                 " see the analogy section.")
    return lines + [text, ""]


def transfer(zero_shot, part):
    lines = ["### The transfer", ""]
    sentences = []
    for row in zero_shot:
        if row["scale"] == "limits" and row["seeds"]:
            sentences.append(f"`{row['agent']}` from `{row['source']}` {_mean(row['return'], row['ci'])}")
    text = ("Zero-shot on the lane (greedy, limits-scaled view; mean return out of 500 ± Student-t 95% CI over seeds): "
            + "; ".join(sentences) + ".") if sentences else "No zero-shot evaluation finished."
    pairs = {}
    for row in part["rows"]:
        pairs.setdefault(row["agent"], {})[row["start"]] = row
    more = []
    for agent, pair in pairs.items():
        if set(pair) != {"finetune", "scratch"}:
            continue
        ft, sc = pair["finetune"], pair["scratch"]
        more.append(f"`{agent}` fine-tuned starts at {_mean(*ft['first10'])} (first 10 episodes) against"
                    f" {_mean(*sc['first10'])} from scratch, and solves in a median {ft['median_episodes_to_solve']}"
                    f" episodes against {sc['median_episodes_to_solve']}")
    if more:
        text += " Fine-tuning against scratch: " + "; ".join(more) + "."
    return lines + [text, "", verdict(part["rows"]), ""]


def verdict(rows) -> str:
    """Whether fine-tuning helped, hurt or did nothing, judged on non-overlapping 95% CIs."""
    sentences = []
    by_agent = {}
    for row in rows:
        by_agent.setdefault(row["agent"], {})[row["start"]] = row
    for agent, pair in by_agent.items():
        if set(pair) != {"finetune", "scratch"}:
            continue
        for window in ("first10", "last10"):
            (ft, ft_ci), (sc, sc_ci) = pair["finetune"][window], pair["scratch"][window]
            if any(math.isnan(v) for v in (ft, ft_ci, sc, sc_ci)):
                outcome = "cannot be judged (too few seeds for a CI)"
            elif ft - ft_ci > sc + sc_ci:
                outcome = "helps"
            elif ft + ft_ci < sc - sc_ci:
                outcome = "hurts"
            else:
                outcome = "makes no significant difference"
            label = "in the first 10 episodes" if window == "first10" else "by the last 10 episodes"
            sentences.append(f"{agent}: starting from the cart-pole policy {outcome} {label}"
                             f" ({ft:.1f} vs {sc:.1f} from scratch).")
    return "Verdict: " + " ".join(sentences) if sentences else "Verdict: no fine-tuning pair finished."


KS_LINE = re.compile(r"The KS path error first passes ([\d.]+) cm/m at peak a_y = ([\d.]+) μg")


def kinematic_domain(validation):
    lines = ["### The kinematic model's domain", ""]
    car = validation.get("car", {})
    limits = {}
    for block in car.get("output", "").split("## Tyre: ")[1:]:
        tyre = block.split()[0]
        match = KS_LINE.search(block)
        if match:
            limits[tyre] = float(match.group(2))
    if not limits:
        return lines + ["The car check printed no KS limit.", ""]
    parts = [f"on the {tyre} car at {value:.2f} μg" for tyre, value in limits.items()]
    below = [tyre for tyre, value in limits.items() if value < POLACK_LIMIT]
    text = ("The kinematic bicycle's path error first passes 1 cm per metre " + " and ".join(parts)
            + f" (`pgmj validate car`), against Polack et al.'s {POLACK_LIMIT} μg. ")
    text += (("On the " + " and ".join(below) + " car it stops matching well below Polack's limit: its tyres"
              " slip at every lateral acceleration, so the kinematic model's error grows from the start. ")
             if below else "Both cars stay kinematic beyond Polack's limit. ")
    above = [tyre for tyre in limits if tyre not in below]
    if above:
        text += ("On the " + " and ".join(above) + " car, whose contacts roll without slip until they slide, it"
                 " holds past Polack's limit, up to where the car slides.")
    return lines + [text, ""]


def what_would_change(out, budget, seeds, plan, mujoco_task, gym_task, agents):
    censored = total = 0
    for task, _, agents_of_task in plan:
        for agent in agents_of_task:
            _, raw = episodes(out, task, agent, seeds, budget.episodes[task])
            total += len(raw)
            censored += raw.count(None)
    planned = sum(len(a) for _, _, a in plan) * seeds
    widths = []
    if gym_task in budget.episodes:
        for agent in agents:
            a, ra = episodes(out, mujoco_task, agent, seeds, budget.episodes[mujoco_task])
            b, rb = episodes(out, gym_task, agent, seeds, budget.episodes[gym_task])
            if len(a) and len(b) and None not in ra + rb:
                _, low, high = median_difference(a, b)
                widths.append(high - low)
    lines = ["### What would change a verdict", ""]
    if widths:
        lines.append(f"- **Seeds:** with {seeds} seeds a row, the MuJoCo–Gym differences of the agents that solved"
                     f" every seed have 95% CIs {_fmt(min(widths))}–{_fmt(max(widths))} episodes wide (median"
                     f" {_fmt(float(np.median(widths)))}): a difference smaller than about half that width cannot be"
                     " told from zero here, and more seeds would narrow the CIs as 1/√n.")
    else:
        lines.append(f"- **Seeds:** {seeds} seeds a row; no MuJoCo–Gym pair solved every seed, so no CI width to quote.")
    lines += [f"- **Budget:** {censored} of the {total} training runs that finished did not solve within their cap"
              f" ({planned - total} of {planned} did not finish: see the failures in the table) and count as the cap;"
              " a larger cap would replace those bounds by counts at or above the cap, which can only raise the"
              " medians that take them in.",
              "- **Tyre:** the analogy's verdict rests on the lane's marginal double integrator, which both tyres"
              " share (measured above); the transfer was measured on the slip car only, the default, and is"
              " not measured here on the rigid car.", ""]
    return lines


def section(out, budget, seeds, parts, mujoco_task, gym_task, agents):
    """The ``## Findings`` lines of the report."""
    lines = ["## Findings", ""]
    if gym_task in budget.episodes:
        lines += paper_claims(out, budget, seeds, mujoco_task, gym_task)
        lines += mujoco_against_gym(out, budget, seeds, agents, mujoco_task, gym_task)
    lines += analogy(parts["analogy"])
    lines += transfer(parts["zero-shot"], parts["transfer"])
    lines += kinematic_domain(parts["validation"])
    lines += what_would_change(out, budget, seeds, budget.training_plan(), mujoco_task, gym_task, agents)
    return lines
