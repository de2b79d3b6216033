"""Statistics over a few seeds: Student-t intervals for means, bootstrap intervals for censored medians.

| quantity                         | function            | interval                                        |
|----------------------------------|---------------------|-------------------------------------------------|
| a mean over seeds (returns)      | `mean_ci`           | Student-t 95%: mean ± t(0.975, n−1)·s/√n         |
| a mean per column (curve bands)  | `mean_ci_columns`   | the same, per column, NaN entries left out       |
| the median of episodes-to-solve  | `censored_median_ci`| percentile bootstrap of the median, unsolved seeds censored at the budget |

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


@functools.lru_cache(maxsize=256)
def _t_quantile(p: float, dof: int) -> float:
    from scipy import stats as scipy_stats  # imported on first use: scipy.stats is slow to import

    return float(scipy_stats.t.ppf(p, dof))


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


__all__ = ["CONFIDENCE", "Episodes", "MeanCI", "MedianCI", "censored_median_ci", "format_mean_ci", "mean_ci",
           "mean_ci_columns", "t_value"]
