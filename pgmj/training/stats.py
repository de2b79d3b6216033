"""Statistics over seeds: estimates and their intervals. (Decisions between two arms, with their tests,
are `pgmj.training.equivalence`'s.)

| quantity                         | function              | interval                                        |
|----------------------------------|-----------------------|-------------------------------------------------|
| a mean over seeds (returns)      | `mean_ci`             | Student-t 95%: mean ± t(0.975, n−1)·s/√n         |
| a mean per column (curve bands)  | `mean_ci_columns`     | the same, per column, NaN entries left out       |
| the median of episodes-to-solve  | `censored_median_ci`  | percentile bootstrap of the median, unsolved seeds censored at the budget |
| the interquartile mean (IQM)     | `iqm_ci`              | stratified percentile bootstrap (rliable's: seeds resampled within each task) |
| a performance profile            | `performance_profile` | the fraction of seeds at or below τ, with the same bootstrap's band |
| where one more run will land     | `prediction_interval` | order statistics X₍ⱼ₎..X₍ₖ₎, coverage (k − j)/(n + 1), distribution-free |
| a count of successes (k of n)    | `wilson_ci`           | Wilson's score interval                          |
| a difference of two medians      | `median_difference`   | percentile bootstrap, seeds resampled within each group |

With 3 seeds t(0.975, 2) = 4.30, with 10 seeds t(0.975, 9) = 2.26: the normal 1.96
is too narrow for the seed counts a study can afford.

An unsolved seed is censored: it needed more than the budget. It sorts above every
solved seed, and a median (or an interval end) that takes it in is a lower bound,
computed with the budget in its place and printed "> N" (`Episodes`): "> 300" when
most seeds did not solve within 300 episodes. Never NaN. The bootstrap's ends are
order statistics of the resampled medians, drawn from a fixed seed, so the same runs
give the same interval.
"""

import dataclasses
import functools
import math

import numpy as np

CONFIDENCE = 0.95
BOOTSTRAP_RESAMPLES = 10_000
BOOTSTRAP_SEED = 0


def t_value(n: int, confidence: float = CONFIDENCE) -> float:
    """Student's t quantile for a two-sided `confidence` interval of a mean over n samples (NaN for n < 2)."""
    if n < 2:
        return math.nan
    return _t_quantile(0.5 + confidence / 2, int(n) - 1)


def t_central_probability(t: float, dof: int) -> float:
    """P(|T| ≤ t) for Student's T with an integer `dof`: the finite series of Abramowitz & Stegun 26.7.3–4,
    θ = atan(t/√ν) (exact up to rounding; scipy.stats takes 0.7 s to import for this one number)."""
    theta = math.atan(t / math.sqrt(dof))
    cos2, term, total = math.cos(theta) ** 2, 1.0, 1.0
    if dof % 2 == 0:  # sin θ · [1 + ½cos²θ + (1·3)/(2·4)cos⁴θ + … up to cos^(ν−2)θ]
        for k in range(1, dof // 2):
            term *= cos2 * (2 * k - 1) / (2 * k)
            total += term
        return math.sin(theta) * total
    if dof == 1:
        return 2 * theta / math.pi
    # (2/π)·[θ + sin θ cos θ · (1 + (2/3)cos²θ + (2·4)/(3·5)cos⁴θ + … up to cos^(ν−3)θ)]
    for k in range(1, (dof - 1) // 2):
        term *= cos2 * (2 * k) / (2 * k + 1)
        total += term
    return 2 / math.pi * (theta + math.sin(theta) * math.cos(theta) * total)


@functools.lru_cache(maxsize=256)
def _t_quantile(p: float, dof: int) -> float:
    """The p-quantile (p > ½) of Student's T: `t_central_probability` = 2p − 1 solved by bisection to rounding."""
    target, low, high = 2 * p - 1, 0.0, 1.0
    while t_central_probability(high, dof) < target:
        high *= 2
    for _ in range(200):
        middle = 0.5 * (low + high)
        if middle in (low, high):
            break
        low, high = (middle, high) if t_central_probability(middle, dof) < target else (low, middle)
    return high


@dataclasses.dataclass(frozen=True)
class MeanCI:
    mean: float
    half_width: float  # NaN when n < 2: one sample has no interval
    n: int

    @property
    def low(self) -> float:
        return self.mean - self.half_width

    @property
    def high(self) -> float:
        return self.mean + self.half_width

    def to_json(self) -> dict:
        return {"mean": _finite_or_none(self.mean), "ci": _finite_or_none(self.half_width), "n": self.n}


def mean_ci(values, confidence: float = CONFIDENCE) -> MeanCI:
    """The mean of the finite values (None and NaN left out) and its Student-t interval's half-width."""
    data = np.asarray([float(v) for v in values if v is not None and math.isfinite(float(v))], dtype=float)
    if len(data) == 0:
        return MeanCI(math.nan, math.nan, 0)
    if len(data) == 1:
        return MeanCI(float(data[0]), math.nan, 1)
    return MeanCI(float(data.mean()), t_value(len(data), confidence) * float(data.std(ddof=1)) / math.sqrt(len(data)),
                  len(data))


def mean_ci_columns(table, confidence: float = CONFIDENCE):
    """Per column of a (seeds, points) table with NaN for missing entries: (mean, half_width, count).

    A column with one value has half-width 0 for drawing (no band) and count 1; a column with none, NaN mean."""
    table = np.asarray(table, dtype=float)
    count = np.sum(~np.isnan(table), axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        total = np.nansum(table, axis=0)
        mean = np.where(count > 0, total / np.maximum(count, 1), np.nan)
        squares = np.nansum((table - mean) ** 2, axis=0)
        std = np.sqrt(squares / np.maximum(count - 1, 1))
        t = np.array([t_value(int(c), confidence) if c >= 2 else 0.0 for c in count])
        half_width = t * std / np.sqrt(np.maximum(count, 1))
    return mean, half_width, count


@dataclasses.dataclass(frozen=True)
class Episodes:
    """An episode count, or a lower bound on one (`censored`: more than `value`, some seed never solved)."""

    value: float
    censored: bool = False

    def __str__(self) -> str:
        number = str(int(self.value)) if self.value == int(self.value) else f"{self.value:.1f}"
        return f"> {number}" if self.censored else number


@dataclasses.dataclass(frozen=True)
class MedianCI:
    """The median of episodes-to-solve over seeds and its 95% bootstrap interval, unsolved seeds censored."""

    median: Episodes
    low: Episodes
    high: Episodes
    solved: int
    n: int
    budget: int

    def __str__(self) -> str:
        return f"{self.median} [{self.low}, {self.high}]"

    def to_json(self) -> dict:
        return {"median": str(self.median), "low": str(self.low), "high": str(self.high), "solved": self.solved,
                "n": self.n, "budget": self.budget}


def _medians(sorted_rows: np.ndarray, budget: int):
    """Medians of rows sorted ascending, censored entries +∞ there: (values, censored).

    A censored entry stands for "more than the budget", so a median that takes one in is a lower
    bound, computed with the budget in its place: (m + budget)/2 for an even count, the budget for an odd."""
    n = sorted_rows.shape[-1]
    lower, upper = sorted_rows[..., (n - 1) // 2], sorted_rows[..., n // 2]
    censored = np.isinf(upper)
    lower, upper = np.where(np.isinf(lower), budget, lower), np.where(censored, budget, upper)
    return (lower + upper) / 2, censored


def censored_median_ci(episodes_to_solve, budget: int, confidence: float = CONFIDENCE,
                       resamples: int = BOOTSTRAP_RESAMPLES, seed: int = BOOTSTRAP_SEED) -> MedianCI:
    """Median of episodes-to-solve and its percentile-bootstrap interval; None (unsolved) counts as > budget.

    `episodes_to_solve` holds one entry a seed: the episode at which it met its criterion, or None
    (or ∞) when it did not within `budget` episodes. The interval's ends are order statistics of the
    bootstrap medians (no interpolation), so every figure is a count or a "> count" bound, never NaN.
    """
    if isinstance(budget, bool) or not isinstance(budget, (int, np.integer)) or budget <= 0:
        raise ValueError(f"budget must be a positive integer (episodes), got {budget!r}")
    values = np.array([math.inf if v is None or not math.isfinite(float(v)) else float(v) for v in episodes_to_solve])
    if len(values) == 0:
        raise ValueError("no seeds to summarise")
    if np.any(values[np.isfinite(values)] > budget):
        raise ValueError(f"an episode count exceeds the budget of {budget}: {values.tolist()}")
    value, censored = _medians(np.sort(values), budget)
    rng = np.random.default_rng(seed)
    draws = np.sort(values[rng.integers(0, len(values), size=(resamples, len(values)))], axis=1)
    boot_values, boot_censored = _medians(draws, budget)
    order = np.argsort(boot_values + 0.25 * boot_censored, kind="stable")  # "> m" sorts just above m
    alpha = (1 - confidence) / 2
    low, high = order[math.floor(alpha * (resamples - 1))], order[math.ceil((1 - alpha) * (resamples - 1))]
    return MedianCI(Episodes(float(value), bool(censored)),
                    Episodes(float(boot_values[low]), bool(boot_censored[low])),
                    Episodes(float(boot_values[high]), bool(boot_censored[high])),
                    int(np.isfinite(values).sum()), len(values), int(budget))


def format_mean_ci(ci: MeanCI, digits: int = 1) -> str:
    """"mean ± half-width" ("mean" alone for one sample, "–" for none)."""
    if ci.n == 0:
        return "–"
    if not math.isfinite(ci.half_width):
        return f"{ci.mean:.{digits}f}"
    return f"{ci.mean:.{digits}f} ± {ci.half_width:.{digits}f}"


def _finite_or_none(value: float):
    return float(value) if math.isfinite(value) else None


def at_cap(episodes_to_solve, cap: int):
    """(values, censored): each seed's episodes to solve, an unsolved one (None or ∞) at `cap` and flagged.

    An unsolved seed needed more than `cap` episodes, so its value is a lower bound. Rank statistics
    (medians, the IQM's trimming, profiles, Mann–Whitney) place it correctly above every solved seed;
    a figure that averages one in is a lower bound, and each function below says when that happens."""
    if isinstance(cap, bool) or not isinstance(cap, (int, np.integer)) or cap <= 0:
        raise ValueError(f"cap must be a positive integer (episodes), got {cap!r}")
    raw = np.array([math.inf if v is None or not math.isfinite(float(v)) else float(v) for v in episodes_to_solve])
    if np.any(raw[np.isfinite(raw)] > cap):
        raise ValueError(f"an episode count exceeds the cap of {cap}: {raw.tolist()}")
    censored = ~np.isfinite(raw)
    return np.where(censored, float(cap), raw), censored


def stratified_resamples(strata, resamples: int = BOOTSTRAP_RESAMPLES, seed: int = BOOTSTRAP_SEED):
    """Bootstrap draws of each stratum (a task: its seeds) resampled within itself, as rliable's
    StratifiedBootstrap does: a list, per stratum, of a (resamples, n_stratum) array of its values."""
    rng = np.random.default_rng(seed)
    out = []
    for values in strata:
        values = np.asarray(values, dtype=float)
        if values.ndim != 1 or len(values) == 0:
            raise ValueError("each stratum must be a non-empty 1-d sequence of scores")
        out.append(values[rng.integers(0, len(values), size=(resamples, len(values)))])
    return out


def iqm(values, axis=-1):
    """The interquartile mean: the mean of the middle half, ⌊n/4⌋ cut at each end (scipy's trim_mean, as rliable)."""
    from scipy import stats as scipy_stats

    return scipy_stats.trim_mean(values, 0.25, axis=axis)


@dataclasses.dataclass(frozen=True)
class IQMCI:
    """An IQM over every seed of every stratum and its stratified-bootstrap interval; `censored`: a lower bound."""

    iqm: float
    low: float
    high: float
    n: int
    censored: bool = False

    def __str__(self) -> str:
        bound = "≥ " if self.censored else ""
        return f"{bound}{self.iqm:.1f} [{self.low:.1f}, {self.high:.1f}]"


def iqm_ci(strata, censored=None, confidence: float = CONFIDENCE, resamples: int = BOOTSTRAP_RESAMPLES,
           seed: int = BOOTSTRAP_SEED) -> IQMCI:
    """IQM of the pooled strata (each a task's seeds) with a percentile interval from `stratified_resamples`.

    `censored` (same shape as `strata`) flags values that are lower bounds (unsolved seeds at the cap,
    `at_cap`): the trimming keeps the middle half, so when a censored value is among those kept the IQM
    is a lower bound and `censored` is set; when every censored value lies in the top quarter, the
    IQM is exact."""
    strata = [np.asarray(values, dtype=float) for values in strata]
    pooled = np.concatenate(strata)
    draws = np.concatenate(stratified_resamples(strata, resamples, seed), axis=1)
    boot = iqm(draws, axis=1)
    alpha = (1 - confidence) / 2
    low, high = np.quantile(boot, [alpha, 1 - alpha])
    bound = False
    if censored is not None:
        flags = np.concatenate([np.asarray(c, dtype=bool) for c in censored])
        cut = len(pooled) // 4
        bound = bool(flags.sum() > cut)  # censored values sort last: more than the top cut reach the middle half
    return IQMCI(float(iqm(pooled)), float(low), float(high), len(pooled), bound)


def performance_profile(strata, taus, confidence: float = CONFIDENCE, resamples: int = 2_000,
                        seed: int = BOOTSTRAP_SEED):
    """The fraction of seeds whose episodes to solve are at most τ, for each τ, pooled over the strata,
    and its stratified-bootstrap band: (fraction, low, high), each of len(taus).

    For episodes to solve lower is better, so this is rliable's score distribution turned round: the
    empirical distribution function. An unsolved seed (∞, or its cap with τ below the cap) never counts
    as solved by τ, so censoring needs no imputation here."""
    taus = np.asarray(taus, dtype=float)
    strata = [np.asarray(values, dtype=float) for values in strata]
    pooled = np.concatenate(strata)
    fraction = (pooled[:, None] <= taus[None, :]).mean(axis=0)
    draws = np.concatenate(stratified_resamples(strata, resamples, seed), axis=1)
    boot = (draws[:, :, None] <= taus[None, None, :]).mean(axis=1)
    alpha = (1 - confidence) / 2
    low, high = np.quantile(boot, [alpha, 1 - alpha], axis=0)
    return fraction, low, high


@dataclasses.dataclass(frozen=True)
class PredictionInterval:
    """Where one more run lands with probability `coverage`: [X₍ⱼ₎, X₍ₖ₎] of n seeds (`high_censored`: "> high")."""

    low: float
    high: float
    coverage: float
    n: int
    high_censored: bool = False

    def contains(self, value: float) -> bool:
        return self.low <= value and (self.high_censored or value <= self.high)

    def __str__(self) -> str:
        high = f"> {self.high:g}" if self.high_censored else f"{self.high:g}"
        return f"[{self.low:g}, {high}] ({100 * self.coverage:.0f}% coverage, {self.n} seeds)"


def median_difference(a, b, resamples=BOOTSTRAP_RESAMPLES, seed=BOOTSTRAP_SEED):
    """median(a) − median(b) with its percentile-bootstrap 95% CI (seeds resampled within each group)."""
    rng = np.random.default_rng(seed)
    da = np.median(a[rng.integers(len(a), size=(resamples, len(a)))], axis=1)
    db = np.median(b[rng.integers(len(b), size=(resamples, len(b)))], axis=1)
    low, high = np.quantile(da - db, [(1 - CONFIDENCE) / 2, (1 + CONFIDENCE) / 2])
    return float(np.median(a) - np.median(b)), float(low), float(high)


def prediction_interval(values, censored=None, confidence: float = CONFIDENCE) -> PredictionInterval:
    """The distribution-free prediction interval for one new draw from the seeds' distribution.

    For n exchangeable seeds, P(X₍ⱼ₎ ≤ X_new ≤ X₍ₖ₎) = (k − j)/(n + 1) (order statistics, no assumption
    on the distribution). This takes the narrowest symmetric pair (j, n + 1 − j) reaching `confidence`;
    with fewer than 2/(1 − confidence) − 1 seeds (39 for 95%) none does, and it returns the widest,
    [X₍₁₎, X₍ₙ₎], with its smaller coverage (n − 1)/(n + 1), stated. Censored values (unsolved, at the
    cap) sort last; an upper end that is one reads "> cap"."""
    values = np.asarray(values, dtype=float)
    n = len(values)
    if n < 2:
        raise ValueError(f"a prediction interval needs at least 2 seeds, got {n}")
    flags = np.zeros(n, dtype=bool) if censored is None else np.asarray(censored, dtype=bool)
    order = np.lexsort((flags, values))
    values, flags = values[order], flags[order]
    j = 1
    while (n + 1 - 2 * (j + 1)) / (n + 1) >= confidence:
        j += 1
    k = n + 1 - j
    return PredictionInterval(float(values[j - 1]), float(values[k - 1]), (k - j) / (n + 1), n, bool(flags[k - 1]))


def wilson_ci(successes: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Wilson's score interval for a proportion, k successes of n: right at 0 and n, unlike the normal one."""
    if n <= 0 or not 0 <= successes <= n:
        raise ValueError(f"successes must be within 0..n and n positive, got {successes} of {n}")
    from scipy import stats as scipy_stats

    z = float(scipy_stats.norm.ppf(0.5 + confidence / 2))
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (0.0 if successes == 0 else centre - half), (1.0 if successes == n else centre + half)


__all__ = ["CONFIDENCE", "Episodes", "IQMCI", "MeanCI", "MedianCI", "PredictionInterval", "censored_median_ci",
           "format_mean_ci", "iqm", "iqm_ci", "mean_ci", "mean_ci_columns", "performance_profile",
           "prediction_interval", "stratified_resamples", "t_value", "wilson_ci"]
