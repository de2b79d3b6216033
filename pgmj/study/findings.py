"""The report's findings: each a question, its verdict, one or two sentences and a small table or a figure, drawn
from the sections; the Summary (`pgmj.study.summary`) is made from the same `Finding`s, never from their text.

| finding                  | from                                                   | verdict on                                   |
|--------------------------|--------------------------------------------------------|----------------------------------------------|
| the paper's claims       | the seed's agents on MuJoCo's and Gym's CartPole-v0    | the paper's single run against a prediction interval for one more run |
| MuJoCo against Gym       | each agent's episodes-to-solve on both (``seeds.csv``)  | equivalent / different / inconclusive at the look where it fell (`pgmj.study.comparison`, `plan.COMPARISON_DESIGN`) |
| the analogy              | the analogy section (slip and rigid car)               | the pole's unstable mode against the car's modes |
| the transfer             | zero-shot on the lane, beside the controls             | seeds keeping the lane (≥ 475) with Wilson CIs |
| fine-tuning              | fine-tuned and scratch runs on the lane                | Mann–Whitney on the episodes to solve        |
| the race                 | the race transfer and the race policies sections       | laps finished; lap / floor IQMs against the declared goal |
| the cross matrix         | policies trained on each world, greedy on every world  | seeds keeping the lane on their own world and on the others |
| the kinematic domain     | ``pgmj validate car``                                  | where KS first errs by 1 cm/m, against Polack's 0.5 μg |

An unsolved seed is censored at its cap (it needed more): the medians that take one in are lower bounds and say
so, and the rank tests count a pair only where its order is certain (Gehan).
"""

import dataclasses
import math

import numpy as np

from pgmj.study import cross as cross_matrix
from pgmj.study import race_cross, race_policies, race_transfer
from pgmj.study.analogy import MARGINAL
from pgmj.study.transfer import KEEP_LANE, NEGATIVE_CONTROL
from pgmj.training import stats

PAPER_CLAIMS = (("actor-critic:paper", 190, "its actor-critic (the Keras example run exactly)"),
                ("linear-reinforce:as-written", 500, "its Monte-Carlo REINFORCE listing, as written"))
DONE_RIGHT = (("actor-critic:paper", "actor-critic"), ("linear-reinforce:as-written", "linear-reinforce"),
              ("reinforce:paper", "reinforce"))
SIGNIFICANCE = 0.05
POLACK_LIMIT = 0.5  # μg: Polack et al.'s consistency limit of the kinematic bicycle
FOREST = "forest-mujoco-vs-gym.png"
COUNTS = "transfer-counts.png"
HEAT_MAPS = "cross-heat-maps.png"
LAP_TIMES = "race-lap-times.png"
RACE_MAP = "race-laps.png"


@dataclasses.dataclass(frozen=True)
class Finding:
    """One finding: its heading, the question the Summary asks, the verdict it gives (a phrase), one or two
    sentences, a small Markdown table, a figure (a PNG beside the report) and the figures it rests on."""

    title: str
    question: str
    verdict: str
    text: str
    table: tuple = ()
    figure: str | None = None
    results: dict = dataclasses.field(default_factory=dict)

    def lines(self) -> list[str]:
        lines = [f"### {self.title}", "", self.text, ""]
        lines += [*self.table, ""] if self.table else []
        lines += [f"![{self.title}]({self.figure})", ""] if self.figure else []
        return lines


def number(value, digits: int = 1) -> str:
    """A figure as a reader wants it: `digits` decimals, whole numbers bare, no signed zero, "–" for none."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    if math.isinf(value):
        return "∞" if value > 0 else "−∞"
    value = float(value)
    text = str(int(round(value))) if value == round(value) else f"{value:.{digits}f}"
    return "0" if float(text) == 0 else text


def counted(n: int, noun: str) -> str:
    """"1 seed", "3 seeds"."""
    return f"{n} {noun}{'s' * (n != 1)}"


def listed(items) -> str:
    """"50, 100, 200 and 400"."""
    items = [str(item) for item in items]
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def _write_png(figure, path) -> None:
    from pgmj.rendering.figures import png
    from pgmj.training.files import atomic_write_bytes

    atomic_write_bytes(path, png(figure))


def control_name(row) -> str:
    """A control's name with its tuned gain written in."""
    return row["policy"].replace("k·", f"{row['k']:g}·") if row.get("k") is not None else row["policy"]


def _count(kept, n) -> str:
    """"k/n [Wilson 95% CI]"."""
    if not n:
        return "–"
    low, high = stats.wilson_ci(kept, n)
    return f"{kept}/{n} [{100 * low:.0f}%, {100 * high:.0f}%]"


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


def solved_text(raw) -> str:
    return f"{sum(v is not None for v in raw)}/{len(raw)} solved"


def paper_claims(out, budget, seeds, mujoco_task, gym_task) -> Finding:
    """The paper's single runs against where one more run of ours lands (a distribution-free prediction interval)."""
    rows, where = [], {}
    for agent, claim, _ in PAPER_CLAIMS:
        for task in (gym_task, mujoco_task):
            cap = budget.episodes[task]
            _, raw = episodes(out, task, agent, budget.seeds_for(task, seeds), cap)
            values, censored = stats.at_cap(raw, cap)
            if len(values) < 2:
                continue
            ci, interval = stats.censored_median_ci(raw, cap), stats.prediction_interval(values, censored)
            inside = interval.contains(claim)
            side = "inside" if inside else "outside, faster" if claim < interval.low else "outside, slower"
            where.setdefault(agent, []).append((task, side))
            rows.append(f"| `{agent}` | ≈{claim} | `{task}` | {ci.median} [{ci.low}, {ci.high}] | {solved_text(raw)} |"
                        f" {interval} | {side} |")
    title, question = "The paper's claims", "Does the paper's single run land where one more of ours would?"
    if not rows:
        return Finding(title, question, "no run of the seed's agents finished", "No run of the seed's agents finished.")
    verdict = "; ".join(f"`{agent}` " + ", ".join(f"{side} on `{task}`" for task, side in found)
                        for agent, found in where.items())
    text = ("The paper reports one run each: ≈190 episodes for its actor-critic and ≈500 for its REINFORCE listing."
            " A single run is judged against where one more of ours would land (order statistics, distribution-free),"
            " not against the median's CI.")
    table = ("| the paper's agent | its run | task | median [95% CI] | solved | one more run lands in | the paper's"
             " run |", "|---|---|---|---|---|---|---|", *rows)
    return Finding(title, question, verdict, text, table, results={"where": where})


def done_right(out, budget, seeds, mujoco_task) -> list[str]:
    """The seed's agents against the same algorithms done right (median difference, bootstrap 95% CI): a table."""
    rows = []
    cap = budget.episodes[mujoco_task]
    for as_written, right in DONE_RIGHT:
        a, ra = episodes(out, mujoco_task, right, budget.seeds_for(mujoco_task, seeds), cap)
        b, rb = episodes(out, mujoco_task, as_written, budget.seeds_for(mujoco_task, seeds), cap)
        if len(a) and len(b):
            diff, low, high = stats.median_difference(a, b)
            rows.append(f"| `{right}` | `{as_written}` | {number(diff)} [{number(low)}, {number(high)}] |"
                        f" {solved_text(ra)} | {solved_text(rb)} |")
    if not rows:
        return []
    return ["### The seed's agents done right", "",
            f"On `{mujoco_task}`: the median difference in episodes to solve, done right minus as written, with its"
            " bootstrap 95% CI (an unsolved seed at the cap).", "",
            "| done right | as written | median difference [95% CI] | solved, done right | solved, as written |",
            "|---|---|---|---|---|", *rows, ""]


def excluded_text(c) -> str:
    """What the data exclude, in words: both ways ("beyond ±X", as % of Gym's median) or one way."""
    if c.excluded_low > 0 or c.excluded_high < 0:
        size = sorted(abs(v) for v in (c.excluded_low, c.excluded_high))
        return f"MuJoCo {'slower' if c.excluded_low > 0 else 'faster'} by {number(size[0])} to {number(size[1])}"
    if math.isfinite(c.excluded_low) and math.isfinite(c.excluded_high):
        return f"beyond ±{number(c.excluded_beyond)} ({100 * c.excluded_beyond / c.median_b:.0f}% of Gym's median)"
    if math.isfinite(c.excluded_low):
        return f"below {number(c.excluded_low)} only"
    if math.isfinite(c.excluded_high):
        return f"above {number(c.excluded_high)} only"
    return "none"


def mujoco_against_gym(out, budget, seeds, agents, mujoco_task, gym_task) -> Finding:
    """Each agent's sequential verdict (`pgmj.study.comparison.verdicts`), the look it fell at, the forest plot."""
    from pgmj.rendering.figures import forest
    from pgmj.study import comparison

    title, question = "MuJoCo against Gym's Euler", "Does an agent learn as fast on MuJoCo's cart-pole as on Gym's?"
    verdicts = comparison.verdicts(out, budget, seeds, agents)
    verdicts = {agent: v for agent, v in verdicts.items() if v.looks}
    if not verdicts:
        return Finding(title, question, "no verdict: too few seeds",
                       "No agent has two or more seeds on both cart-poles, so there is no verdict.")
    design = budget.comparison_design(seeds)
    looks = listed(design.looks)
    text = (f"Declared before the runs (`pgmj.study.plan.COMPARISON_DESIGN`): looks at {looks} seeds an arm; a shift"
            f" within ±{100 * design.margin_fraction:.0f}% of Gym's median at the first look is equivalence (TOST);"
            f" each family spends α = {design.alpha} over the looks by Lan–DeMets' O'Brien–Fleming function, with"
            f" Holm across the {len(verdicts)} agents. An agent stops at the look where its verdict falls.")
    rows = ["| agent | verdict | at look (seeds an arm) | MuJoCo: solved, median | Gym: solved, median |"
            " margin (episodes) | shifts excluded (repeated CI) |", "|---|---|---|---|---|---|---|"]
    plotted = []
    for agent, v in verdicts.items():
        last = v.looks[-1]
        arms = comparison.arms(out, budget, seeds, [agent])[agent]
        fell = f"{v.look} ({design.looks[v.look - 1]})" if v.look else f"– ({v.seeds})"
        rows.append(f"| `{agent}` | **{v.verdict}** | {fell} | {solved_text(arms[0][:v.seeds])}, {number(last.median_a)} |"
                    f" {solved_text(arms[1][:v.seeds])}, {number(last.median_b)} | ±{number(v.margin)} |"
                    f" {excluded_text(last)} |")
        plotted.append((agent, [(f"look {k + 1} ({c.n_a} seeds)", c.median_a - c.median_b, c.excluded_low,
                                 c.excluded_high) for k, c in enumerate(v.looks)]))
    _write_png(forest(plotted, {agent: v.margin for agent, v in verdicts.items()},
                      f"{mujoco_task} − {gym_task}: median shift and repeated CI at each look, ±margin dashed",
                      "episodes to solve, MuJoCo − Gym"), out / FOREST)
    found = {kind: [a for a, v in verdicts.items() if v.verdict == kind]
             for kind in ("equivalent", "different", "inconclusive", "open")}
    decided = len(found["equivalent"]) + len(found["different"])
    verdict = f"{decided} of {len(verdicts)} decided: " + "; ".join(
        f"{kind} " + ", ".join(f"`{a}`" + (f" (look {verdicts[a].look})" if verdicts[a].look else "") for a in names)
        for kind, names in found.items() if names)
    results = {agent: {"verdict": v.verdict, "look": v.look, "seeds": v.seeds, "margin": v.margin}
               for agent, v in verdicts.items()}
    return Finding(title, question, verdict, text, tuple(rows), FOREST, results)


def design_table(out, budget, seeds, agents, gym_task) -> list[str]:
    """What a fixed design at the first look's seeds can detect: the 80%-power shift and the seeds an arm that
    the margin would need, simulated from each agent's Gym seeds at Holm's strictest step (α/k)."""
    from pgmj.training import equivalence

    cap = budget.episodes[gym_task]
    rows = []
    first = budget.seeds_for(gym_task, seeds)
    for agent in agents:
        _, reference = episodes(out, gym_task, agent, first, cap)
        if sum(v is not None for v in reference) < 2:
            continue
        alpha = equivalence.ALPHA / len(agents)
        mdd = equivalence.minimum_detectable_shift(reference, cap, len(reference), alpha)
        needed = equivalence.seeds_needed(reference, cap, equivalence.EQUIVALENCE_MARGIN, alpha)
        rows.append(f"| `{agent}` | {len(reference)} | {'none within the cap' if math.isinf(mdd) else f'{100 * mdd:.0f}%'}"
                    f" | {'more than 200' if math.isinf(needed) else needed} |")
    if not rows:
        return []
    return ["### What a fixed design can detect", "",
            f"Simulated from each agent's Gym seeds (Gehan's test, 80% power, α = {equivalence.ALPHA}/{len(agents)},"
            " Holm's first step): the smallest shift detected at the first look's seeds, and the seeds an arm that"
            f" a shift of {100 * equivalence.EQUIVALENCE_MARGIN:.0f}% would need.", "",
            "| agent | seeds an arm | detectable shift (% of Gym's median) | seeds an arm for 10% |", "|---|---|---|---|",
            *rows, ""]


def analogy(part) -> Finding:
    title, question = "The analogy", "Is the car's lane a cart-pole?"
    if "lane_max_real" not in part:
        return Finding(title, question, "see the analogy section",
                       "This study's analogy section predates the structured figures; see its section.")
    marginal = abs(part["lane_max_real"]) < MARGINAL and part["slip_max_real"] < 0
    holds = part["pole_unstable"] > 0 and marginal
    verdict = ("in its signs and observations, not its dynamics" if holds else
               "the measured modes do not fit the reading; see the analogy section")
    text = (f"The pole has an unstable mode at {number(part['pole_unstable'], 2)} 1/s (a tilt doubles every"
            f" {number(part['pole_doubling_ms'], 0)} ms), while the car's lane errors are a marginal double integrator"
            " on either tyre. " + ("So the analogy holds for the sign structure and the observation layout, not for"
                                   " the dynamics: the pole must be caught, the car's heading stays where it is put."
                                   if holds else "The measured modes do not fit that reading."))
    table = ("| system | eigenvalues (1/s) |", "|---|---|",
             f"| the pole, upright | {number(part['pole_unstable'], 2)} |",
             f"| the lane errors (e_y, e_ψ) | {part['lane_eigenvalues']} |",
             f"| the slip car's yaw and sideslip | {part['slip_modes']} |",
             f"| the single-track model | {part['single_track_modes']} |",
             f"| the rigid car | {part['rigid_modes']} (faster than a control step) |")
    return Finding(title, question, verdict, text, table, part.get("figure"),
                   {"pole_unstable": part["pole_unstable"], "holds": holds})


def closed_loop_finding(part) -> str:
    """The closed-loop check's sentences (`pgmj.study.closed_loop.finding`), a space before them; "" without one."""
    from pgmj.study.closed_loop import finding

    sentence = finding(part)
    return " " + sentence if sentence else ""


def transfer(out, zero_shot, controls=()) -> Finding:
    """Zero-shot on the lane: every agent's seeds together per (speed, view), beside the controls; the figure."""
    from pgmj.rendering.figures import counts_beside_controls

    title, question = "The transfer", "Does a cart-pole policy keep the car's lane zero-shot?"
    pooled = {}
    for row in zero_shot:
        kept = [r >= KEEP_LANE for r in row.get("per_seed") or []]
        total = pooled.setdefault((row.get("speed", 2.0), row["scale"]), [0, 0])
        total[0] += sum(kept)
        total[1] += len(kept)
    if not any(n for _, n in pooled.values()):
        return Finding(title, question, "no zero-shot evaluation finished", "No zero-shot evaluation finished.")
    best = {}
    for c in controls:
        if c["kept"] > best.get(c["speed"], {"kept": -1})["kept"]:
            best[c["speed"]] = c
    rows = ["| speed (m/s) | view | seeds keeping the lane, every agent [Wilson 95% CI] | the best control: episodes |",
            "|---|---|---|---|"]
    for (speed, scale), (kept, n) in sorted(pooled.items(), key=lambda item: item[0][0]):
        label = f"{scale} (negative control)" if scale == NEGATIVE_CONTROL else scale
        control = best.get(speed)
        shown = f"{control_name(control)}: {control['kept']}/{control['episodes']}" if control else "–"
        rows.append(f"| {speed:g} | {label} | {_count(kept, n)} | {shown} |")
    groups = []
    for speed in sorted({speed for speed, _ in pooled}):
        bars = []
        for row in zero_shot:
            if row.get("speed", 2.0) == speed and row.get("per_seed"):
                kept = sum(r >= KEEP_LANE for r in row["per_seed"])
                n = len(row["per_seed"])
                label = f"{row['agent']} from {row['source'].split('/')[-1]}, {row['scale']}"
                bars.append((label, kept, n, *stats.wilson_ci(kept, n), False))
        for c in controls:
            if c["speed"] == speed:
                kept, n = c["kept"], c["episodes"]
                bars.append((control_name(c), kept, n, *stats.wilson_ci(kept, n), True))
        groups.append((f"{speed:g} m/s", bars))
    text = (f"Greedy on the lane, never trained there: a seed keeps it when its mean return is ≥ {KEEP_LANE:.0f} of"
            " 500, and only seeds that solved their own cart-pole count. The controls (grey) are one-line rules on the"
            " same lane.")
    figure = None
    if any(bars for _, bars in groups):
        figure = COUNTS
        _write_png(counts_beside_controls(groups, "zero-shot seeds keeping the lane, beside the controls"),
                   out / COUNTS)
    verdict = "; ".join(f"{scale} at {speed:g} m/s {kept}/{n}" for (speed, scale), (kept, n) in sorted(pooled.items(), key=lambda item: item[0][0]))
    return Finding(title, question, verdict, text, tuple(rows), figure,
                   {"kept": {f"{scale}@{speed:g}": counts for (speed, scale), counts in pooled.items()}})


def solving_test(finetune, scratch):
    """(z, two-sided p) of Mann–Whitney on the episodes to solve, fine-tuned against scratch, an unsolved seed above
    the cap (`pgmj.training.equivalence.common_cap_z`); None for a section cached before the per-seed counts."""
    from pgmj.training.equivalence import common_cap_z

    if "episodes_per_seed" not in finetune or "episodes_per_seed" not in scratch:
        return None
    cap = finetune["cap"]
    (a, ca), (b, cb) = stats.at_cap(finetune["episodes_per_seed"], cap), stats.at_cap(scratch["episodes_per_seed"], cap)
    z = float(common_cap_z(a[None], ca[None], b[None], cb[None], cap)[0])
    return z, math.erfc(abs(z) / math.sqrt(2))


def _p(p) -> str:
    return "p < 0.001" if p < 0.001 else f"p = {p:.3f}"


def solving_sentence(agent, finetune, scratch, alpha=SIGNIFICANCE) -> str | None:
    """Whether the fine-tuned seeds solve sooner than the scratch ones (`solving_test`), in one sentence."""
    test = solving_test(finetune, scratch)
    if test is None:
        return None
    z, p = test
    cap = finetune["cap"]
    (_, ca), (_, cb) = stats.at_cap(finetune["episodes_per_seed"], cap), stats.at_cap(scratch["episodes_per_seed"], cap)
    counts = (f"a median {finetune['median_episodes_to_solve']} episodes against {scratch['median_episodes_to_solve']},"
              f" {int((~ca).sum())}/{len(ca)} solved against {int((~cb).sum())}/{len(cb)} within {cap}; Mann–Whitney,"
              f" two-sided {_p(p)}")
    if p >= alpha:
        return f"{agent}: fine-tuned and scratch seeds solve in no significantly different episodes ({counts})."
    return f"{agent}: the fine-tuned seeds solve {'sooner' if z < 0 else 'later'} than the scratch ones ({counts})."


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


def finetune_heading(part) -> str:
    """The report's heading of the fine-tuning table (`pgmj.study.report`)."""
    return f"Fine-tuning against training from scratch ({finetune_setting(part)})"


def _window_outcome(finetune, scratch, window) -> str:
    (ft, ft_ci), (sc, sc_ci) = finetune[window], scratch[window]
    if any(math.isnan(v) for v in (ft, ft_ci, sc, sc_ci)):
        return "cannot be judged (too few seeds for a CI)"
    if ft - ft_ci > sc + sc_ci:
        return "helps"
    if ft + ft_ci < sc - sc_ci:
        return "hurts"
    return "makes no significant difference"


def verdict(rows) -> str:
    """Whether fine-tuning helped, hurt or did nothing, judged on non-overlapping 95% CIs; a sentence a judgement."""
    sentences = []
    for agent, finetune, scratch in finetune_pairs(rows):
        for window, label in (("first10", "in the first 10 episodes"), ("last10", "by the last 10 episodes")):
            sentences.append(f"{agent}: starting from the cart-pole policy {_window_outcome(finetune, scratch, window)}"
                             f" {label} ({finetune[window][0]:.1f} vs {scratch[window][0]:.1f} from scratch).")
        solving = solving_sentence(agent, finetune, scratch)
        if solving:
            sentences.append(solving)
    return "Verdict: " + " ".join(sentences) if sentences else "Verdict: no fine-tuning pair finished."


def fine_tuning(part) -> Finding | None:
    """Fine-tuned against scratch: a row an agent (returns, episodes to solve, Mann–Whitney, the greedy lane)."""
    pairs = finetune_pairs(part["rows"])
    if not pairs:
        return None
    rows = ["| agent | first 10 episodes: fine-tuned, scratch | median episodes to solve: fine-tuned, scratch |"
            " Mann–Whitney | greedy, keeping the lane: fine-tuned, scratch |", "|---|---|---|---|---|"]
    verdicts = {}
    for agent, ft, sc in pairs:
        test = solving_test(ft, sc)
        if test is None:
            verdicts[agent] = f"first 10 episodes: {_window_outcome(ft, sc, 'first10')}"
            shown = "–"
        else:
            z, p = test
            verdicts[agent] = ("solves in no different episodes" if p >= SIGNIFICANCE
                               else f"solves {'sooner' if z < 0 else 'later'}")
            shown = _p(p)
        rows.append(f"| `{agent}` | {number(ft['first10'][0])}, {number(sc['first10'][0])} |"
                    f" {ft['median_episodes_to_solve']}, {sc['median_episodes_to_solve']} | {shown} |"
                    f" {kept_text(ft.get('greedy_per_seed'))}, {kept_text(sc.get('greedy_per_seed'))} |")
    text = (f"Fine-tuning the cart-pole policy against training from scratch on {finetune_setting(part)}: the"
            " episodes to solve compared by Mann–Whitney, an unsolved seed ranked above the cap.")
    return Finding("Fine-tuning", "Does a cart-pole policy give the car's training a head start?",
                   "; ".join(f"`{agent}` {v}" for agent, v in verdicts.items()), text, tuple(rows),
                   results={"verdicts": verdicts})


def race(transfer_part, policies_part, out) -> Finding | None:
    """The race: the cart-pole policies' laps by view beside the references, and the race policies' laps finished
    and their lap / floor IQMs (`pgmj.study.race_policies`) against the declared goal; the lap-time figure."""
    rows, verdicts, results = [], [], {}
    if transfer_part and transfer_part.get("rows"):
        for scale in race_transfer.RACE_TRANSFER:
            mine = [r for r in transfer_part["rows"] if r["scale"] == scale]
            k, n = sum(r["finished"] for r in mine), sum(r["drives"] for r in mine)
            label = f"{scale} (negative control)" if scale == NEGATIVE_CONTROL else scale
            rows.append(f"| cart-pole policies, {label} view | {_count(k, n) if n else 'no source solved'} | – |")
            if n:
                verdicts.append(f"cart-pole policies through the {label} view finished {k}/{n}")
        for name in race_transfer.REFERENCES:
            mine = [r for r in transfer_part["references"] if r["policy"] == name]
            rows.append(f"| {name} | {_count(sum(r['finished'] for r in mine), len(mine))} | – |")
    figure = None
    if policies_part and policies_part.get("policies"):
        for policy in policies_part["policies"]:
            s = policy["held_out"]
            iqm = "–" if s["iqm"] is None else f"{s['iqm']:.3f} [{s['iqm_ci'][0]:.3f}, {s['iqm_ci'][1]:.3f}]"
            rows.append(f"| {policy['name']} (laps of {race_policies.RACE_LAPS}) |"
                        f" {_count(s['finished'], s['attempted'])}, {s['unfinished']} unfinished | {iqm} |")
        goal = policies_part.get("goal")
        results = {"goal": goal}
        verdicts.append(f"race PPO: {race_policies.goal_words(goal)}")
        figure = lap_time_figure(policies_part, out)
    if not rows:
        return None
    text = ("On the held-out tracks: laps finished (the cart-pole policies steer through the lane's views, one lap"
            " from rest), and each race policy's finished laps over the track's floor as an IQM, unfinished laps"
            " counted apart.")
    table = ("| driver | laps finished [Wilson 95% CI] | lap / floor, IQM [95% CI] |", "|---|---|---|", *rows)
    return Finding("The race", "Does a cart-pole policy, or a PPO trained on the race, drive the race?",
                   "; ".join(verdicts), text, table, figure, results)


def race_cross_findings(cross_part, finetune_part) -> list:
    """The race's cross matrix and its fine-tuning (`pgmj.study.race_cross`) as findings (None where absent); the
    fine-tuning's verdict with Mann–Whitney on the episodes to the laps criterion (`solving_test`)."""
    starts = race_cross.finetune_starts(finetune_part)
    test = solving_test(starts["finetune"], starts["scratch"]) if {"finetune", "scratch"} <= set(starts) else None
    found = (race_cross.finding(cross_part), race_cross.finetune_finding(finetune_part, test))
    return [None if fields is None else Finding(**fields) for fields in found]


def lap_time_figure(part, out):
    """Lap 1 from rest against the track's floor (`pgmj.rendering.figures.lap_times`) on each held-out track: the
    median over its starts of the finished first laps (None where none finished) of the baseline and of the best
    PPO seed (`race_policies.judge`); None where the race section has no policies."""
    from pgmj.rendering.figures import lap_times

    policies = part.get("policies") if part else None
    if not policies:
        return None
    goal = part.get("goal") or {}
    shown = [p for p in policies if p["kind"] == "driver" and p["name"] == "racing-line"]
    shown += [p for p in policies if p["name"] == goal.get("best")]
    tracks = list(part["tracks"])
    drivers = {}
    for policy in shown:
        firsts = {track: [r["lap_times"][0] for r in policy["rows"] if r["track"] == track and r["lap_times"]]
                  for track in tracks}
        label = "racing line (baseline)" if policy["kind"] == "driver" else f"{policy['name']} (best)"
        drivers[label] = [float(np.median(firsts[t])) if firsts[t] else None for t in tracks]
    floor = [part["floors"][t]["from_rest"] for t in tracks]
    _write_png(lap_times(tracks, drivers, floor, "lap 1 from rest against the floor (median over the finished starts)"),
               out / LAP_TIMES)
    return LAP_TIMES


def track_map_figure(part, out):
    """The race laps drawn on the track map with its racing line (`pgmj.study.race_films.lap_map`) where the race
    section has each driver's path on a track ({"paths": {track: {driver: [[x, y], ...]}}}); None where it has not."""
    from pgmj.study.race_films import lap_map

    paths = part.get("paths") if part else None
    if not paths:
        return None
    name, drivers = next(iter(paths.items()))
    lap_map(out / RACE_MAP, name, drivers, f"{name}: each driver's laps")
    return RACE_MAP


def cross(part, out) -> Finding | None:
    """The cross matrix as heat maps (one panel a setting and agent) and the seeds kept on their own world and on
    the others."""
    from pgmj.rendering.figures import heat_maps

    if not part or not part.get("cells"):
        return None
    labels = {world.name: world.label for world in cross_matrix.every_world()}
    panels, rows = [], []
    for road, speed in cross_matrix.SETTINGS:
        key = cross_matrix.setting_key(road, speed)
        for agent in cross_matrix.AGENTS:
            cells = [c for c in part["cells"] if c["setting"] == key and c["agent"] == agent]
            if not cells:
                continue
            trained = list(dict.fromkeys(c["trained"] for c in cells))
            evaluated = list(dict.fromkeys(c["evaluated"] for c in cells))
            by = {(c["trained"], c["evaluated"]): c for c in cells}
            matrix = [[by[t, e]["kept"] / by[t, e]["n"] if (t, e) in by and by[t, e]["n"] else math.nan
                       for e in evaluated] for t in trained]
            texts = [[f"{by[t, e]['kept']}/{by[t, e]['n']}" if (t, e) in by else "" for e in evaluated]
                     for t in trained]
            panels.append((f"{agent}, {road} at {speed:g} m/s", [labels.get(t, t) for t in trained],
                           [labels.get(e, e) for e in evaluated], matrix, texts))
            own = [c for c in cells if c["trained"] == c["evaluated"]]
            other = [c for c in cells if c["trained"] != c["evaluated"]]
            rows.append((f"{road} at {speed:g} m/s", agent, sum(c["kept"] for c in own), sum(c["n"] for c in own),
                         sum(c["kept"] for c in other), sum(c["n"] for c in other)))
    if not panels:
        return None
    _write_png(heat_maps(panels, "seeds keeping the lane: trained on (rows), evaluated on (columns)",
                         label="fraction of seeds"), out / HEAT_MAPS)
    text = (f"Each agent trained on MuJoCo's car, the kinematic bicycle and the single track, then greedy on all"
            f" three; a cell is the fraction of seeds whose mean return is ≥ {KEEP_LANE:.0f} of 500.")
    table = ("| setting | agent | kept on its own world | kept on the others |", "|---|---|---|---|",
             *(f"| {setting} | `{agent}` | {_count(k, n)} | {_count(ko, no)} |"
               for setting, agent, k, n, ko, no in rows))
    verdict = "; ".join(f"`{agent}` on the {setting}: its own world {k}/{n}, the others {ko}/{no}"
                        for setting, agent, k, n, ko, no in rows)
    return Finding("The cross matrix", "Does replacing the equations change what the agent learns?", verdict, text,
                   table, HEAT_MAPS, {"rows": rows})


def kinematic_domain(validation) -> Finding:
    """The car check's KS limits: its returned figures ``TYRE.ks_limit`` (`pgmj.checks.goals.recording`)."""
    title, question = "The kinematic model's domain", "Up to what lateral acceleration is the car kinematic?"
    figures = validation.get("car", {}).get("measured", {})
    limits = {key.split(".")[0]: value for key, value in figures.items()
              if key.endswith(".ks_limit") and value is not None}
    if not limits:
        return Finding(title, question, "the car check returned no KS limit", "The car check returned no KS limit.")
    parts = [f"on the {tyre} car at {value:.2f} μg" for tyre, value in limits.items()]
    below = [tyre for tyre, value in limits.items() if value < POLACK_LIMIT]
    above = [tyre for tyre in limits if tyre not in below]
    text = ("The kinematic bicycle's path error first passes 1 cm per metre " + " and ".join(parts)
            + f" (`pgmj validate car`), against Polack et al.'s {POLACK_LIMIT} μg.")
    if below:
        text += (" On the " + " and ".join(below) + " car it stops matching well below Polack's limit: its tyres slip"
                 " at every lateral acceleration.")
    if above:
        text += (" On the " + " and ".join(above) + " car, whose contacts roll until they slide, it holds past"
                 " Polack's limit.")
    verdict = "; ".join(f"{tyre} car to {value:.2f} μg" for tyre, value in limits.items())
    return Finding(title, question, verdict + f" (Polack: {POLACK_LIMIT} μg)", text, results={"limits": limits})


def what_would_change(out, budget, seeds, plan, gym_task) -> list[str]:
    censored = total = 0
    for task, _, agents_of_task in plan:
        for agent in agents_of_task:
            _, raw = episodes(out, task, agent, 10 ** 9, budget.episodes[task])
            total += len(raw)
            censored += raw.count(None)
    lines = ["### What would change a verdict", ""]
    if gym_task in budget.episodes:
        lines.append(f"- **Seeds:** {counted(seeds, 'seed')} a row, and the MuJoCo–Gym comparison's looks. An open or"
                     " inconclusive verdict is a design too small for its margin; its repeated CI narrows as 1/√n.")
    else:
        lines.append(f"- **Seeds:** {counted(seeds, 'seed')} a row; this budget has no MuJoCo–Gym comparison.")
    lines += [f"- **Budget:** {censored} of the {total} training runs did not solve within their cap and count as"
              " the cap. A larger cap can only raise the medians that take them in.",
              "- **Tyre:** the analogy rests on the lane's marginal double integrator, which both tyres share. The"
              " transfer was measured on the slip car only.", ""]
    return lines


def collect(out, budget, seeds, parts, mujoco_task, gym_task, agents) -> list[Finding]:
    """Every finding of the report, in its order (the Summary's rows and the Findings' sections)."""
    found = []
    if gym_task in budget.episodes:
        found += [paper_claims(out, budget, seeds, mujoco_task, gym_task),
                  mujoco_against_gym(out, budget, seeds, agents, mujoco_task, gym_task)]
    found += [analogy(parts["analogy"]), transfer(out, parts["zero-shot"], parts.get("controls", ()))]
    found += [f for f in (fine_tuning(parts["transfer"]), race(parts.get("race-transfer"), parts.get("race"), out),
                          *race_cross_findings(parts.get("race-cross"), parts.get("race-finetune")),
                          cross(parts.get("cross"), out)) if f is not None]
    found.append(kinematic_domain(parts["validation"]))
    return found


def section(found, out, budget, seeds, gym_task) -> list[str]:
    """The ``## Findings`` lines of the report: each finding, then what would change a verdict."""
    lines = ["## Findings", ""]
    for finding in found:
        lines += finding.lines()
    return lines + what_would_change(out, budget, seeds, budget.training_plan(), gym_task)
