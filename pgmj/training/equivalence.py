"""Deciding between two arms of seeds: different, equivalent, or inconclusive, and the difference the data exclude.

| question                              | function                   | method                                                   |
|---------------------------------------|----------------------------|----------------------------------------------------------|
| is there a shift between the arms?    | `gehan_z`, `compare`       | Gehan's generalised Wilcoxon (Mann–Whitney for right-censored data), two-sided |
| is the shift within ±margin?          | `compare`                  | TOST: two one-sided Gehan tests at shifts −margin and +margin |
| which shifts do the data exclude?     | `compare` (`excluded_*`)   | the one-sided tests inverted over shifts (a Hodges–Lehmann/Moses-type interval) |
| many agents at once                   | `holm`, `decide`           | Holm's step-down adjustment of either family of p-values  |
| what a design can detect              | `power`, `minimum_detectable_shift`, `seeds_needed` | the Mann–Whitney test simulated on draws from a reference arm |
| the same, looked at as seeds are added | `SequentialDesign`, `decide_sequentially` | both families at each look against group-sequential boundaries (`pgmj.training.sequential`: α spent by O'Brien–Fleming), Holm across agents |

**Censoring.** An unsolved seed needed more than its cap (`stats.at_cap`). Gehan's pair score counts
x > y only where that is certain (y solved and x above it, or x unsolved at or above a solved y),
and 0 where it is not (two unsolved seeds). When both arms share one cap, this is exactly the
Mann–Whitney test with the unsolved seeds tied at the cap, so the p-value needs no imputation. A
shifted arm (b + d) is censored at cap + d; the test then assumes the two arms' censoring is alike,
which holds approximately while few seeds are censored. Where many are, the exclusion limits come
out infinite: the data exclude nothing there, and the verdict says so.

**Verdict.** At α = 0.05 after Holm across the family: "equivalent" when the TOST rejects (a shift
beyond the margin is excluded both ways), else "different" when the two-sided test rejects, else
"inconclusive". Every verdict carries the 90% exclusion limits: shifts below `excluded_low` and above
`excluded_high` are rejected by the one-sided tests at 5% each.

The p-values use the normal approximation with Mantel's permutation variance (ties included),
which is scipy's ``mannwhitneyu(method="asymptotic", use_continuity=False)`` when nothing is censored.
"""

import dataclasses
import math

import numpy as np

ALPHA = 0.05
EQUIVALENCE_MARGIN = 0.10  # ± this fraction of the reference arm's median episodes to solve, declared before any run
POWER = 0.80
SIMULATIONS = 2_000
SIMULATION_SEED = 0


def pair_scores(a, ca, b, cb):
    """Gehan's pair scores of every a_i against every b_j: +1 certainly greater, −1 certainly less, 0 unknown.

    Works on the trailing axes: a (..., n), b (..., m) -> (..., n, m)."""
    a, ca, b, cb = a[..., :, None], ca[..., :, None], b[..., None, :], cb[..., None, :]
    greater = ~cb & ((a > b) | (ca & (a >= b)))
    less = ~ca & ((a < b) | (cb & (b >= a)))
    return greater.astype(float) - less.astype(float)


def gehan_z(a, ca, b, cb):
    """Gehan's standardised statistic, a against b (positive: a tends larger); batched over leading axes.

    W = Σᵢⱼ U(aᵢ, bⱼ); under exchangeability Var W = n·m/(N(N − 1))·Σₖ sₖ², sₖ each pooled value's score
    against all others (Mantel 1967). Returns 0 where the variance is 0 (every pair undetermined or tied)."""
    values = np.concatenate([a, b], axis=-1)
    flags = np.concatenate([ca, cb], axis=-1)
    n, m = a.shape[-1], b.shape[-1]
    total = n + m
    s = pair_scores(values, flags, values, flags).sum(axis=-1)
    w = s[..., :n].sum(axis=-1)  # the a–a pairs cancel, leaving W
    variance = n * m / (total * (total - 1)) * (s ** 2).sum(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(variance > 0, w / np.sqrt(np.where(variance > 0, variance, 1.0)), 0.0)


def _normal_sf(z):
    from scipy.special import ndtr

    return ndtr(-np.asarray(z, dtype=float))


def one_sided_p(a, ca, b, cb, shift, alternative: str, chunk: int = 64):
    """p of H₀ "a − b ≤ shift" (`alternative` "greater") or "a − b ≥ shift" ("less"), per shift (an array);
    the shifts in chunks, so that 50 seeds an arm and thousands of shifts stay within a few MB."""
    shift = np.atleast_1d(np.asarray(shift, dtype=float))
    z = np.empty(len(shift))
    for start in range(0, len(shift), chunk):
        d = shift[start:start + chunk]
        b_ = b[None, :] + d[:, None]
        z[start:start + chunk] = gehan_z(np.broadcast_to(a, (len(d), len(a))), np.broadcast_to(ca, (len(d), len(a))),
                                         b_, np.broadcast_to(cb, b_.shape))
    return _normal_sf(z) if alternative == "greater" else _normal_sf(-z)


def common_cap_z(a, ca, b, cb, cap):
    """`gehan_z` for arms censored at one cap, through mid-ranks (batched over rows, O(N log N) a row).

    With one cap, Gehan's pooled score is sₖ = 2·rankₖ − N − 1 with an unsolved seed ranked just above
    the cap (above a seed solved at the cap), which is the Mann–Whitney statistic with ties."""
    from scipy.stats import rankdata

    pooled = np.concatenate([np.where(ca, cap + 0.5, a), np.where(cb, cap + 0.5, b)], axis=-1)
    n, m = a.shape[-1], b.shape[-1]
    total = n + m
    s = 2 * rankdata(pooled, axis=-1) - total - 1
    variance = n * m / (total * (total - 1)) * (s ** 2).sum(axis=-1)
    return np.where(variance > 0, s[..., :n].sum(axis=-1) / np.sqrt(np.where(variance > 0, variance, 1.0)), 0.0)


@dataclasses.dataclass(frozen=True)
class Comparison:
    """Arm a against reference arm b: the shift a − b in episodes, its tests and what the data exclude."""

    median_a: float
    median_b: float
    margin: float
    p_difference: float  # two-sided, unadjusted
    p_equivalence: float  # TOST: the larger one-sided p at ∓margin, unadjusted
    excluded_low: float  # shifts below this are excluded (−∞: none)
    excluded_high: float  # shifts above this are excluded (+∞: none)
    n_a: int
    n_b: int
    censored_a: int
    censored_b: int
    verdict: str = ""  # set by `decide`, after Holm
    p_difference_holm: float = math.nan
    p_equivalence_holm: float = math.nan

    @property
    def excluded_beyond(self) -> float:
        """The data exclude shifts larger than this in size, either way (∞: not both ways)."""
        return max(-self.excluded_low, self.excluded_high)


def compare(a, b, cap_a: int, cap_b: int, margin_fraction: float = EQUIVALENCE_MARGIN,
            alpha: float = ALPHA, margin: float | None = None) -> Comparison:
    """Episodes to solve of arm a (None: unsolved) against reference arm b: Gehan, TOST at ±margin, exclusion limits
    (each one-sided test at `alpha`).

    The margin is `margin` episodes, or else `margin_fraction` of b's median (its censored median, a lower bound
    when half of b is unsolved)."""
    from pgmj.training.stats import at_cap

    va, ca = at_cap(a, cap_a)
    vb, cb = at_cap(b, cap_b)
    if len(va) < 2 or len(vb) < 2:
        raise ValueError(f"each arm needs at least 2 seeds, got {len(va)} and {len(vb)}")
    margin = margin_fraction * float(np.median(vb)) if margin is None else float(margin)
    z0 = float(gehan_z(va, ca, vb, cb))
    p_difference = float(min(1.0, 2 * _normal_sf(abs(z0))))
    p_equivalence = float(max(one_sided_p(va, ca, vb, cb, -margin, "greater")[0],
                              one_sided_p(va, ca, vb, cb, margin, "less")[0]))
    # The one-sided statistics change only where a shift makes some aᵢ = bⱼ + d: scan those, their midpoints
    # and a point beyond each end.
    knots = np.unique((va[:, None] - vb[None, :]).ravel())
    grid = np.concatenate([[knots[0] - 1.0], knots, (knots[:-1] + knots[1:]) / 2, [knots[-1] + 1.0]])
    grid.sort()
    # p("greater") rises with the shift and p("less") falls (b + d moves past a), so each boundary is found by
    # bisection over the grid: the first grid point past the rejected ones (the statistics are constant between knots)
    kept_low = _first(len(grid), lambda i: one_sided_p(va, ca, vb, cb, grid[i], "greater")[0] >= alpha)
    rejected_high = _first(len(grid), lambda i: one_sided_p(va, ca, vb, cb, grid[i], "less")[0] < alpha)
    excluded_low = -math.inf if kept_low == 0 else math.inf if kept_low == len(grid) else float(grid[kept_low])
    excluded_high = (math.inf if rejected_high == len(grid) else -math.inf if rejected_high == 0
                     else float(grid[rejected_high - 1]))
    return Comparison(float(np.median(va)), float(np.median(vb)), margin, p_difference, p_equivalence,
                      excluded_low, excluded_high, len(va), len(vb), int(ca.sum()), int(cb.sum()))


def _first(n: int, holds) -> int:
    """The first index in range(n) where the monotone predicate `holds` (False … False True … True); n if none."""
    low, high = 0, n
    while low < high:
        middle = (low + high) // 2
        low, high = (low, middle) if holds(middle) else (middle + 1, high)
    return low


def holm(p_values) -> np.ndarray:
    """Holm's step-down adjusted p-values: the k-th smallest times (m − k + 1), made monotone, capped at 1."""
    p = np.asarray(p_values, dtype=float)
    order = np.argsort(p, kind="stable")
    scaled = np.maximum.accumulate(p[order] * (len(p) - np.arange(len(p))))
    adjusted = np.empty_like(p)
    adjusted[order] = np.minimum(scaled, 1.0)
    return adjusted


def decide(comparisons, alpha: float = ALPHA) -> list[Comparison]:
    """Each comparison's verdict after Holm across the family (both families: difference and equivalence)."""
    comparisons = list(comparisons)
    if not comparisons:
        return []
    p_diff = holm([c.p_difference for c in comparisons])
    p_equiv = holm([c.p_equivalence for c in comparisons])
    out = []
    for c, pd, pe in zip(comparisons, p_diff, p_equiv):
        verdict = "equivalent" if pe < alpha else "different" if pd < alpha else "inconclusive"
        out.append(dataclasses.replace(c, verdict=verdict, p_difference_holm=float(pd), p_equivalence_holm=float(pe)))
    return out


def power(reference, cap: int, n: int, shift: float, alpha: float = ALPHA, simulations: int = SIMULATIONS,
          seed: int = SIMULATION_SEED) -> float:
    """The two-sided test's power to detect `shift` episodes with n seeds an arm, both drawn from `reference`.

    Each simulated design draws n seeds for each arm with replacement from the reference arm's values
    (None: unsolved), adds `shift` to one arm's solved seeds (a seed pushed past the cap becomes
    unsolved), and applies the test at `alpha` (pass α/k for Holm's first step over k agents)."""
    from pgmj.training.stats import at_cap

    values, censored = at_cap(reference, cap)
    rng = np.random.default_rng(seed)
    pick_a = rng.integers(0, len(values), size=(simulations, n))
    pick_b = rng.integers(0, len(values), size=(simulations, n))
    ca = censored[pick_a]
    shifted = np.where(ca, values[pick_a], values[pick_a] + shift)
    ca = ca | (shifted > cap)  # pushed past the cap: unsolved
    a = np.where(ca, float(cap), shifted)
    z = common_cap_z(a, ca, values[pick_b], censored[pick_b], cap)
    return float(np.mean(2 * _normal_sf(np.abs(z)) < alpha))


def minimum_detectable_shift(reference, cap: int, n: int, alpha: float = ALPHA, target: float = POWER,
                             fractions=np.arange(0.02, 1.001, 0.02), **kwargs) -> float:
    """The smallest shift, as a fraction of the reference median (a step of `fractions`, found by bisection),
    detected with probability `target` by n seeds an arm (`power`, faster arm: a negative shift); ∞ if none is."""
    from pgmj.training.stats import at_cap

    median = float(np.median(at_cap(reference, cap)[0]))
    fractions = np.asarray(fractions, dtype=float)
    detects = lambda k: power(reference, cap, n, -fractions[k] * median, alpha, **kwargs) >= target
    if not detects(len(fractions) - 1):
        return math.inf
    low, high = -1, len(fractions) - 1  # power grows with the shift (the draws are the same for every shift)
    while high - low > 1:
        middle = (low + high) // 2
        low, high = (low, middle) if detects(middle) else (middle, high)
    return float(fractions[high])


def seeds_needed(reference, cap: int, fraction: float, alpha: float = ALPHA, target: float = POWER,
                 candidates=(5, 10, 15, 20, 25, 30, 40, 50, 60, 80, 100, 150, 200), **kwargs) -> float:
    """The fewest seeds an arm (of `candidates`) that detect a shift of `fraction` of the median with
    probability `target`; ∞ if none of them does."""
    from pgmj.training.stats import at_cap

    median = float(np.median(at_cap(reference, cap)[0]))
    for n in candidates:
        if power(reference, cap, n, -fraction * median, alpha, **kwargs) >= target:
            return n
    return math.inf


@dataclasses.dataclass(frozen=True)
class SequentialDesign:
    """A group-sequential comparison, declared before any run: looks at `looks` seeds an arm, equivalence at
    ±`margin_fraction` of the reference arm's median at the first look (held for the later looks, so that the
    hypotheses do not move), α spent over the looks by `spending` (`pgmj.training.sequential`) in each family
    (difference, two-sided; equivalence, each arm of the TOST one-sided), Holm across the agents."""

    looks: tuple
    margin_fraction: float = EQUIVALENCE_MARGIN
    alpha: float = ALPHA
    spending: str = "obrien-fleming"

    @property
    def fractions(self) -> tuple:
        from pgmj.training.sequential import fractions_of

        return fractions_of(self.looks)

    def boundary(self, look: int, level: float, sides: int) -> float:
        """The z boundary at `look` (0-based) for a hypothesis tested at `level`."""
        from pgmj.training.sequential import boundaries

        return boundaries(self.fractions, level, sides, self.spending)[look]


@dataclasses.dataclass(frozen=True)
class SequentialVerdict:
    """One agent's course through a `SequentialDesign`: its verdict, the look (1-based) at which it fell (None
    while open or when inconclusive at the end), and its comparison at every look it reached, whose exclusion
    limits are repeated confidence limits (each one-sided test at the look's boundary for level α / m)."""

    verdict: str  # "equivalent", "different", "inconclusive" (every look reached, none rejected) or "open"
    look: int | None
    seeds: int  # seeds an arm at the last look it reached
    looks: tuple  # Comparison at each look reached
    margin: float

    @property
    def open(self) -> bool:
        return self.verdict == "open"


def _z_of_p(p: float) -> float:
    from scipy.special import ndtri

    return float(-ndtri(min(max(p, 1e-300), 1.0)))


def decide_sequentially(arms: dict, cap_a: int, cap_b: int, design: SequentialDesign) -> dict:
    """{name: SequentialVerdict} of arms {name: (a, b)} (episodes to solve per seed, None unsolved, by seed) under
    `design`. Look k takes the first looks[k] seeds of each arm; an agent stops at the look where either family
    rejects (equivalence first: a shift within the margin that is not zero is equivalent), and is "open" at a look
    it has not the seeds for. A pure function of the seeds: the study's runner and the report call it alike."""
    from pgmj.training.sequential import holm_step

    m = len(arms)
    first = design.looks[0]
    margins = {}
    for name, (a, b) in arms.items():
        if len(a) >= first and len(b) >= first:
            from pgmj.training.stats import at_cap

            margins[name] = design.margin_fraction * float(np.median(at_cap(b[:first], cap_b)[0]))
    comparisons = {name: [] for name in arms}
    equivalent, different, stopped = {}, {}, {}
    for k, n in enumerate(design.looks):
        live = [name for name in margins if name not in stopped and len(arms[name][0]) >= n and len(arms[name][1]) >= n]
        if not live:
            break
        repeated = 1 - float(_normal_cdf(design.boundary(k, design.alpha / m, 1)))  # the RCI's one-sided level
        z_equivalence, z_difference = {}, {}
        for name in live:
            a, b = arms[name]
            c = compare(a[:n], b[:n], cap_a, cap_b, alpha=repeated, margin=margins[name])
            comparisons[name].append(c)
            z_difference[name] = abs(_z_of_p(c.p_difference / 2))
            z_equivalence[name] = _z_of_p(c.p_equivalence)
        holm_step(z_equivalence, equivalent, m, design.fractions, k, design.alpha, 1, design.spending)
        holm_step(z_difference, different, m, design.fractions, k, design.alpha, 2, design.spending)
        for name in live:
            if name in equivalent or name in different:
                stopped[name] = k
    verdicts = {}
    for name in arms:
        looks = tuple(comparisons[name])
        seeds = looks[-1].n_a if looks else min(len(arms[name][0]), len(arms[name][1]))
        if name in equivalent:
            verdict, look = "equivalent", equivalent[name] + 1
        elif name in different:
            verdict, look = "different", different[name] + 1
        elif len(looks) == len(design.looks):
            verdict, look = "inconclusive", None
        else:
            verdict, look = "open", None
        verdicts[name] = SequentialVerdict(verdict, look, seeds, looks, margins.get(name, math.nan))
    return verdicts


def _normal_cdf(z):
    from scipy.special import ndtr

    return ndtr(z)


__all__ = ["ALPHA", "Comparison", "EQUIVALENCE_MARGIN", "POWER", "SequentialDesign", "SequentialVerdict", "common_cap_z",
           "compare", "decide", "decide_sequentially", "gehan_z", "holm", "minimum_detectable_shift", "one_sided_p",
           "pair_scores", "power", "seeds_needed"]
