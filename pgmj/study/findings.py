"""The report's findings: each a short paragraph with its figure, its CI and a verdict, drawn from the sections.

| finding              | from                                                   | verdict on                                   |
|----------------------|--------------------------------------------------------|----------------------------------------------|
| the paper's claims   | the seed's agents on MuJoCo's and Gym's CartPole-v0    | the paper's single run against a prediction interval for one more run |
| MuJoCo against Gym   | each agent's episodes-to-solve on both (``seeds.csv``)  | equivalent / different / inconclusive: TOST at ±10% of Gym's median and Gehan's Mann–Whitney, Holm across agents (`pgmj.training.equivalence`), with the shifts the data exclude |
| the analogy          | the analogy section (slip and rigid car)               | the pole's unstable mode against the car's modes |
| the transfer         | zero-shot, fine-tuned and scratch on the lane          | seeds keeping the lane (≥ 475) with Wilson CIs; fine-tuning by non-overlapping Student-t CIs of the returns and Mann–Whitney on the episodes to solve |
| the kinematic domain | ``pgmj validate car``                                  | where KS first errs by 1 cm/m, against Polack's 0.5 μg |
| what would change    | the seed counts, caps and tyres above                  | one sentence each                            |

An unsolved seed is censored at its cap (it needed more): the medians and IQMs that take one in are
lower bounds and say so, and the rank tests count a pair only where its order is certain (Gehan).
"""

import math

import numpy as np

from pgmj.study import cross
from pgmj.study.analogy import MARGINAL
from pgmj.study.transfer import KEEP_LANE, NEGATIVE_CONTROL
from pgmj.study import race_ppo, race_transfer
from pgmj.training import stats

PAPER_CLAIMS = (("actor-critic:paper", 190, "its actor-critic (the Keras example run exactly)"),
                ("linear-reinforce:as-written", 500, "its Monte-Carlo REINFORCE listing, as written"))
DONE_RIGHT = (("actor-critic:paper", "actor-critic"), ("linear-reinforce:as-written", "linear-reinforce"),
              ("reinforce:paper", "reinforce"))
SIGNIFICANCE = 0.05
POLACK_LIMIT = 0.5  # μg: Polack et al.'s consistency limit of the kinematic bicycle


def control_name(row) -> str:
    """A control's name with its tuned gain written in."""
    return row["policy"].replace("k·", f"{row['k']:g}·") if row.get("k") is not None else row["policy"]


def _wilson(row) -> str:
    low, high = stats.wilson_ci(row["kept"], row["episodes"])
    return f"[{100 * low:.0f}%, {100 * high:.0f}%]"


def kept_text(per_seed) -> str:
    """"k/n seeds [Wilson 95% CI]" of per-seed returns at or above `KEEP_LANE` ("–" where not recorded)."""
    if not per_seed:
        return "– (per-seed returns not recorded)"
    kept = sum(r >= KEEP_LANE for r in per_seed)
    low, high = stats.wilson_ci(kept, len(per_seed))
    return f"{kept}/{len(per_seed)} seeds [{100 * low:.0f}%, {100 * high:.0f}%]"


def episodes(out, task, agent, seeds, cap):
    """Per-seed episodes to solve from OUT/seeds.csv (`pgmj.study.seeds`): an array with an unsolved seed at
    `cap`, and the same with None there."""
    from pgmj.study import seeds as seed_rows

    raw = [r["episodes_to_solve"] for r in seed_rows.select(seed_rows.read(out), task, agent) if r["seed"] < seeds]
    return np.array([cap if v is None else v for v in raw], dtype=float), raw


def _fmt(x):
    return f"{x:.0f}" if float(x) == int(x) else f"{x:.1f}"


def _mean(mean, half_width) -> str:
    """"m ± h", or "m (one seed)" where there is no interval."""
    if half_width is None or not math.isfinite(half_width):
        return f"{mean:.1f} (no CI: one seed)"
    return f"{mean:.1f} ± {half_width:.1f}"


def solved_text(raw) -> str:
    return f"{sum(v is not None for v in raw)}/{len(raw)} solved"


def _median_text(raw, cap):
    return f"{stats.censored_median_ci(raw, cap)}, {solved_text(raw)}"


def paper_claims(out, budget, seeds, mujoco_task, gym_task):
    lines = ["### The paper's claims", ""]
    sentences = []
    for agent, claim, what in PAPER_CLAIMS:
        parts = []
        for task in (gym_task, mujoco_task):
            cap = budget.episodes[task]
            _, raw = episodes(out, task, agent, budget.seeds_for(task, seeds), cap)
            if not raw:
                continue
            ci = stats.censored_median_ci(raw, cap)
            values, censored = stats.at_cap(raw, cap)
            if len(values) < 2:
                continue
            interval = stats.prediction_interval(values, censored)
            inside = interval.contains(claim)
            verdict = ("one more run landing there is consistent with these seeds" if inside else
                       "outside where one more run lands" + (" (faster)" if claim < interval.low else " (slower)"))
            parts.append(f"on `{task}` a median {ci.median} episodes [95% CI {ci.low}, {ci.high}], {solved_text(raw)};"
                         f" a single run's prediction interval {interval}: {claim} is {verdict}")
        if parts:
            sentences.append(f"The paper reports one run of ≈{claim} episodes for {what} (`{agent}`); a single run is"
                             " judged against where one more run of ours would land (order statistics,"
                             " distribution-free), not against the median's CI: " + "; ".join(parts) + ".")
    right = []
    for as_written, done_right in DONE_RIGHT:
        task = mujoco_task
        cap = budget.episodes[task]
        a, ra = episodes(out, task, done_right, budget.seeds_for(task, seeds), cap)
        b, rb = episodes(out, task, as_written, budget.seeds_for(task, seeds), cap)
        if len(a) and len(b):
            diff, low, high = stats.median_difference(a, b)
            right.append(f"`{done_right}` against `{as_written}` on `{task}`: {_fmt(diff)} episodes"
                         f" [{_fmt(low)}, {_fmt(high)}] ({solved_text(ra)} against {solved_text(rb)})")
    if right:
        sentences.append("Done right (median difference, bootstrap 95% CI, unsolved seeds at the cap): "
                         + "; ".join(right) + ".")
    return lines + [" ".join(sentences) or "No run of the seed's agents finished.", ""]


def _shift(value) -> str:
    return "−∞" if value == -math.inf else "∞" if value == math.inf else _fmt(round(value, 1))


def excluded_text(c) -> str:
    """What the data exclude, in words: both ways ("beyond ±X", as % of Gym's median) or one way."""
    if c.excluded_low > 0 or c.excluded_high < 0:
        size = sorted(abs(v) for v in (c.excluded_low, c.excluded_high))
        return (f"MuJoCo {'slower' if c.excluded_low > 0 else 'faster'} by {_shift(size[0])} to {_shift(size[1])}"
                " episodes; other shifts excluded")
    if math.isfinite(c.excluded_low) and math.isfinite(c.excluded_high):
        return (f"excludes shifts beyond ±{_fmt(round(c.excluded_beyond, 1))}"
                f" ({100 * c.excluded_beyond / c.median_b:.0f}% of Gym's median)")
    if math.isfinite(c.excluded_low):
        return f"excludes shifts below {_shift(c.excluded_low)} only"
    if math.isfinite(c.excluded_high):
        return f"excludes shifts above {_shift(c.excluded_high)} only"
    return "excludes no shift"


def mujoco_against_gym(out, budget, seeds, agents, mujoco_task, gym_task):
    """Each agent's verdict (`pgmj.training.equivalence`), the IQMs, what this design can detect, the profiles."""
    from pgmj.study import profiles
    from pgmj.training import equivalence

    cap_m, cap_g = budget.episodes[mujoco_task], budget.episodes[gym_task]
    margin = equivalence.EQUIVALENCE_MARGIN
    lines = ["### MuJoCo against Gym's Euler", "",
             f"Episodes to solve under the paper's criterion, `{mujoco_task}` against `{gym_task}` (MuJoCo's exact"
             " RK4 physics against Gym's 0.02 s Euler step). The shift is MuJoCo minus Gym. Declared before the"
             f" runs (`pgmj.training.equivalence`): equivalence is a shift within ±{100 * margin:.0f}% of Gym's"
             " median, tested by TOST; difference by a two-sided Gehan test (Mann–Whitney for censored seeds:"
             " an unsolved seed is known only to exceed its cap); both families Holm-corrected across the"
             f" {len(agents)} agents at α = {equivalence.ALPHA}. The plausible shifts are those neither one-sided"
             " test rejects (a 90% interval). IQM: the interquartile mean with its stratified-bootstrap 95% CI,"
             " \"≥\" where unsolved seeds reach the middle half.", "",
             "| agent | MuJoCo: solved, median, IQM [95% CI] | Gym: solved, median, IQM [95% CI] | margin (episodes) |"
             " plausible shifts (90%) | p difference (Holm) | p equivalence (Holm) | verdict |",
             "|---|---|---|---|---|---|---|---|"]
    comparisons, arms, names = [], {}, []
    for agent in agents:
        _, ra = episodes(out, mujoco_task, agent, budget.seeds_for(mujoco_task, seeds), cap_m)
        _, rb = episodes(out, gym_task, agent, budget.seeds_for(gym_task, seeds), cap_g)
        if len(ra) < 2 or len(rb) < 2:
            continue
        comparisons.append(equivalence.compare(ra, rb, cap_m, cap_g))
        arms[agent] = {"MuJoCo": ra, "Gym": rb}
        names.append(agent)
    decided = equivalence.decide(comparisons)
    for agent, c in zip(names, decided):
        ra, rb = arms[agent]["MuJoCo"], arms[agent]["Gym"]
        lines.append(f"| {agent} | {_arm_text(ra, cap_m)} | {_arm_text(rb, cap_g)} | ±{_fmt(round(c.margin, 1))} |"
                     f" [{_shift(c.excluded_low)}, {_shift(c.excluded_high)}] | {c.p_difference_holm:.3f} |"
                     f" {c.p_equivalence_holm:.3f} | **{c.verdict}**; {excluded_text(c)} |")
    if not decided:
        return lines + ["", "No agent has two or more seeds on both.", ""]
    counts = {v: [a for a, c in zip(names, decided) if c.verdict == v] for v in ("equivalent", "different", "inconclusive")}
    summary = "; ".join(f"{v}: " + ", ".join(f"`{a}`" for a in found) for v, found in counts.items() if found)
    lines += ["", f"Verdicts — {summary}."]
    lines += _design(arms, names, cap_g, len(names)) + [""]
    if max(cap_m, cap_g) > 0 and arms:
        png = out / "profiles-cartpole-mujoco-vs-gym.png"
        profiles.plot(arms, max(cap_m, cap_g), png, f"{mujoco_task} against {gym_task}: fraction of seeds solved by τ")
        lines += [f"![performance profiles]({png.name})", ""]
    return lines


def _arm_text(raw, cap) -> str:
    values, censored = stats.at_cap(raw, cap)
    return f"{solved_text(raw)}, {stats.censored_median_ci(raw, cap).median}, {stats.iqm_ci([values], [censored])}"


def _design(arms, names, cap, family) -> list[str]:
    """What this design can detect: the 80%-power shift at its seed count and the seeds that the margin needs,
    simulated from each agent's Gym seeds at Holm's strictest step (α/k)."""
    from pgmj.training import equivalence

    alpha = equivalence.ALPHA / family
    parts = []
    for agent in names:
        reference = arms[agent]["Gym"]
        if sum(v is not None for v in reference) < 2:
            continue
        mdd = equivalence.minimum_detectable_shift(reference, cap, len(reference), alpha)
        needed = equivalence.seeds_needed(reference, cap, equivalence.EQUIVALENCE_MARGIN, alpha)
        parts.append(f"`{agent}` {'none within the cap' if math.isinf(mdd) else f'{100 * mdd:.0f}%'} with"
                     f" {len(reference)} seeds, {'more than 200' if math.isinf(needed) else needed} seeds an arm for"
                     f" {100 * equivalence.EQUIVALENCE_MARGIN:.0f}%")
    if not parts:
        return []
    return ["", f"What the design can detect (80% power, α = {alpha:.4f}, Holm's first step over {family} agents; the"
            " Gehan test simulated on draws from each agent's Gym seeds): the smallest detectable shift as a fraction"
            " of Gym's median, and the seeds an arm that a shift of the margin would need — " + "; ".join(parts) + "."]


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
    text += closed_loop_finding(part.get("closed_loop"))  # issue 22 item 5
    return lines + [text, ""]


def closed_loop_finding(part):
    from pgmj.study.closed_loop import finding

    sentence = finding(part)
    return " " + sentence if sentence else ""


def transfer(zero_shot, part, controls=()):
    lines = ["### The transfer", ""]
    by_speed = {}
    for row in zero_shot:
        if row["seeds"]:
            by_speed.setdefault(row.get("speed", 2.0), {}).setdefault((row["agent"], row["source"]), []).append(row)
    sentences = []
    for speed, pairs in by_speed.items():
        agents = "; ".join(f"`{agent}` " + ", ".join(
            f"{row['scale']}{' (negative control)' if row['scale'] == NEGATIVE_CONTROL else ''}"
            f" {kept_text(row.get('per_seed'))}" for row in rows)
            + (f" ({rows[0]['dropped']} dropped: their cart-pole run did not solve)" if rows[0].get("dropped") else "")
            for (agent, _), rows in pairs.items())
        mine = [c for c in controls if c["speed"] == speed]
        reference = "; ".join(f"{control_name(c)} {c['kept']}/{c['episodes']} episodes {_wilson(c)}" for c in mine)
        sentences.append(f"at {speed:g} m/s, {agents}" + (f" — against the controls: {reference}" if mine else ""))
    text = ("Zero-shot on the lane (greedy; the views and speeds declared before the run, `pgmj.study.transfer`):"
            f" the seeds whose policy kept the lane (mean return ≥ {KEEP_LANE:.0f} of 500), with a Wilson 95% CI —"
            " the per-seed returns are bimodal, so a count says what a mean ± t-CI hides — " + "; ".join(sentences)
            + ".") if sentences else "No zero-shot evaluation finished."
    more = []
    for agent, ft, sc in finetune_pairs(part["rows"]):
        more.append(f"`{agent}` fine-tuned starts at {_mean(*ft['first10'])} (first 10 episodes) against"
                    f" {_mean(*sc['first10'])} from scratch, and solves in a median {ft['median_episodes_to_solve']}"
                    f" episodes against {sc['median_episodes_to_solve']}; greedy, the lane kept by"
                    f" {kept_text(ft.get('greedy_per_seed'))} fine-tuned against {kept_text(sc.get('greedy_per_seed'))}")
    if more:
        text += f" Fine-tuning against scratch ({finetune_setting(part)}): " + "; ".join(more) + "."
    return lines + [text, "", verdict(part["rows"]), ""]


def finetune_pairs(rows) -> list:
    """[(agent, fine-tuned row, scratch row)] of the transfer section's rows, for each agent that has both."""
    by_agent = {}
    for row in rows:
        by_agent.setdefault(row["agent"], {})[row["start"]] = row
    return [(agent, pair["finetune"], pair["scratch"]) for agent, pair in by_agent.items()
            if set(pair) == {"finetune", "scratch"}]


def finetune_setting(part) -> str:
    """Where fine-tuning met scratch: the lane's speed and the view (a section cached before issue 22's change
    ran at 2 m/s on the limits view)."""
    return f"the lane at {part.get('speed', 2.0):g} m/s, both on the {part.get('view', 'limits')} view"


def solving_sentence(agent, finetune, scratch, alpha=0.05, more: str = "") -> str | None:
    """Whether the fine-tuned seeds solve sooner than the scratch ones: episodes to solve (gym criterion), an unsolved
    seed above the cap, by Mann–Whitney with ties (`pgmj.training.equivalence.common_cap_z`; normal approximation,
    two-sided); `more` goes inside its parentheses. None for a section cached before the per-seed counts were kept."""
    from pgmj.training.equivalence import common_cap_z
    from pgmj.training.stats import at_cap

    if "episodes_per_seed" not in finetune or "episodes_per_seed" not in scratch:
        return None
    cap = finetune["cap"]
    (a, ca), (b, cb) = at_cap(finetune["episodes_per_seed"], cap), at_cap(scratch["episodes_per_seed"], cap)
    z = float(common_cap_z(a[None], ca[None], b[None], cb[None], cap)[0])
    p = math.erfc(abs(z) / math.sqrt(2))
    shown = "p < 0.001" if p < 0.001 else f"p = {p:.3f}"
    counts = (f"a median {finetune['median_episodes_to_solve']} episodes against {scratch['median_episodes_to_solve']},"
              f" {int((~ca).sum())}/{len(a)} solved against {int((~cb).sum())}/{len(b)} within {cap}; Mann–Whitney, an unsolved"
              f" seed above the cap, two-sided {shown}{more}")
    if p >= alpha:
        return f"{agent}: fine-tuned and scratch seeds solve in no significantly different episodes ({counts})."
    return f"{agent}: the fine-tuned seeds solve {'sooner' if z < 0 else 'later'} than the scratch ones ({counts})."


def finetune_heading(part) -> str:
    """The report's heading of the fine-tuning table (`pgmj.study.report`), which the summary links to."""
    return f"Fine-tuning against training from scratch ({finetune_setting(part)})"


def verdict(rows) -> str:
    """Whether fine-tuning helped, hurt or did nothing, judged on non-overlapping 95% CIs."""
    sentences = []
    for agent, finetune, scratch in finetune_pairs(rows):
        for window in ("first10", "last10"):
            (ft, ft_ci), (sc, sc_ci) = finetune[window], scratch[window]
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
        solving = solving_sentence(agent, finetune, scratch)
        if solving:
            sentences.append(solving)
    return "Verdict: " + " ".join(sentences) if sentences else "Verdict: no fine-tuning pair finished."


def kinematic_domain(validation):
    """The car check's KS limits: its returned figures ``TYRE.ks_limit`` (`pgmj.checks.goals.recording`)."""
    lines = ["### The kinematic model's domain", ""]
    figures = validation.get("car", {}).get("measured", {})
    limits = {key.split(".")[0]: value for key, value in figures.items()
              if key.endswith(".ks_limit") and value is not None}
    if not limits:
        return lines + ["The car check returned no KS limit.", ""]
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


def what_would_change(out, budget, seeds, plan, mujoco_task, gym_task):
    censored = total = 0
    for task, _, agents_of_task in plan:
        for agent in agents_of_task:
            _, raw = episodes(out, task, agent, budget.seeds_for(task, seeds), budget.episodes[task])
            total += len(raw)
            censored += raw.count(None)
    planned = sum(len(a) * budget.seeds_for(task, seeds) for task, _, a in plan)
    lines = ["### What would change a verdict", ""]
    if gym_task in budget.episodes:
        comparison = budget.seeds_for(gym_task, seeds)
        lines.append(f"- **Seeds:** {seeds} seeds a row ({comparison} on MuJoCo's and Gym's paper cart-poles)."
                     " An inconclusive verdict is a design too small for its margin:"
                     " the seeds an arm that would resolve the margin are given under MuJoCo against Gym, simulated"
                     " from the measured spread, and the plausible shifts narrow as 1/√n.")
    else:
        lines.append(f"- **Seeds:** {seeds} seeds a row; this budget has no MuJoCo–Gym comparison.")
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
    lines += transfer(parts["zero-shot"], parts["transfer"], parts.get("controls", ()))
    lines += race_transfer.verdict(parts.get("race-transfer"))
    lines += race_ppo.verdict(parts.get("race"))
    lines += kinematic_domain(parts["validation"])
    lines += cross.findings(parts.get("cross"))
    lines += what_would_change(out, budget, seeds, budget.training_plan(), mujoco_task, gym_task)
    return lines
