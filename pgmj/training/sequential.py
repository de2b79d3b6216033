"""Group-sequential tests: α spent over looks at the data, and Holm's step-down across hypotheses tested at them.

| question                                    | function             | method                                                   |
|---------------------------------------------|----------------------|----------------------------------------------------------|
| how much α may be spent by information t?   | `spent`              | Lan & DeMets (1983), one side at level a: O'Brien–Fleming-type 2 − 2Φ(z₁₋ₐ/₂/√t), or Pocock-type a·ln(1 + (e − 1)t) |
| the z boundary at each look                 | `boundaries`         | the looks' z statistics as Brownian motion (independent increments), integrated numerically look by look (Armitage, McPherson & Rowe 1969; Jennison & Turnbull 2000, ch. 19) |
| many hypotheses, each looked at repeatedly  | `holm_step`, `holm_at_looks` | the sequentially rejective Holm procedure for group-sequential designs (Maurer & Bretz 2013; Ye et al. 2013): hypothesis i tested at level α/(number not yet rejected), its boundaries those of the whole design at that level |

A look k at n_k seeds an arm of at most n_K has information fraction t_k = n_k / n_K. The boundary c_k is
the z a statistic must reach at look k, given that it stayed below c_1 … c_{k−1}, so that the probability of
crossing at or before look k under the null is exactly `spent`(t_k) on each side. `sides=2` tests |z| (a
two-sided test at level α: α/2 spent each way, gsDesign's convention); `sides=1` tests z one way at level α
(each arm of a TOST).

Known values (Jennison & Turnbull table 2.3, gsDesign's sfLDOF): 4 equally spaced looks, two-sided α = 0.05,
O'Brien–Fleming-type spending: 4.333, 2.963, 2.359, 2.014 (tests/test_sequential.py).
"""

import functools
import math

import numpy as np

SPENDING = ("obrien-fleming", "pocock")
GRID_STEP = 0.004  # of the score S = z·√t, whose sd is ≤ 1: the boundaries to ~1e-4 (against the known values)
GRID_HALF_WIDTH = 9.0


def _phi(x):
    from scipy.special import ndtr

    return ndtr(x)


def _phi_inverse(p):
    from scipy.special import ndtri

    return ndtri(p)


def spent(t, alpha: float, spending: str = "obrien-fleming"):
    """α spent on one side by information fraction t (0 < t ≤ 1), that side's level `alpha`: `spent(1) == alpha`."""
    t = np.asarray(t, dtype=float)
    if spending == "obrien-fleming":
        return 2 - 2 * _phi(_phi_inverse(1 - alpha / 2) / np.sqrt(t))
    if spending == "pocock":
        return alpha * np.log(1 + (math.e - 1) * t)
    raise ValueError(f"unknown spending function {spending!r}; valid: {', '.join(SPENDING)}")


def fractions_of(looks) -> tuple:
    """Information fractions t_k = n_k / n_K of looks at n_1 < … < n_K seeds an arm."""
    looks = tuple(int(n) for n in looks)
    if not looks or any(n <= 0 for n in looks) or any(b <= a for a, b in zip(looks, looks[1:])):
        raise ValueError(f"looks must be increasing positive seed counts, got {looks}")
    return tuple(n / looks[-1] for n in looks)


@functools.lru_cache(maxsize=256)
def boundaries(fractions: tuple, alpha: float, sides: int = 2, spending: str = "obrien-fleming") -> tuple:
    """The z boundary at each look (module doc); `fractions` increasing, the last 1 (a design's end)."""
    from scipy.optimize import brentq

    if sides not in (1, 2):
        raise ValueError(f"sides must be 1 or 2, got {sides}")
    if not 0 < alpha < 1:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    grid = np.arange(-GRID_HALF_WIDTH, GRID_HALF_WIDTH + GRID_STEP / 2, GRID_STEP)
    weights = np.full(len(grid), GRID_STEP)
    weights[[0, -1]] /= 2  # the trapezoid rule
    budget = sides * np.diff(np.concatenate([[0.0], spent(np.asarray(fractions), alpha / sides, spending)]))
    density, previous, found = None, 0.0, []
    for t, target in zip(fractions, budget):
        spread = math.sqrt(t - previous)

        def crossing(c, density=density, spread=spread, t=t):
            """P(cross at this look, not before) for boundary c on z: over the scores still in the continuation."""
            b = c * math.sqrt(t)
            if density is None:
                upper = 1 - _phi(b / spread)
                return (2 if sides == 2 else 1) * upper
            up = 1 - _phi((b - grid) / spread)
            down = _phi((-b - grid) / spread) if sides == 2 else 0.0
            return float(np.sum(weights * density * (up + down)))

        if target <= 0:
            c = math.inf
        else:
            c = brentq(lambda c: crossing(c) - target, 0.0, 40.0, xtol=1e-10)
        found.append(float(c))
        # the sub-density of the score at this look on its continuation region
        b = c * math.sqrt(t)
        if density is None:
            new = np.exp(-0.5 * (grid / spread) ** 2) / (spread * math.sqrt(2 * math.pi))
        else:
            from scipy.signal import fftconvolve

            offsets = GRID_STEP * np.arange(-(len(grid) - 1), len(grid))  # the increment's density on the grid
            kernel = np.exp(-0.5 * (offsets / spread) ** 2) / (spread * math.sqrt(2 * math.pi))
            new = fftconvolve(weights * density, kernel)[len(grid) - 1:2 * len(grid) - 1]
        inside = (np.abs(grid) < b) if sides == 2 else (grid < b)
        density, previous = np.where(inside, new, 0.0), t
    return tuple(found)


def crossing_probability(fractions: tuple, bounds, sides: int = 2, draws: int = 200_000, seed: int = 0) -> float:
    """P(any |z_k| ≥ c_k) (or z_k ≥ c_k, one-sided) under the null, by simulating the looks' Brownian motion: the
    check of `boundaries` by another method."""
    rng = np.random.default_rng(seed)
    steps = np.diff(np.concatenate([[0.0], fractions]))
    scores = np.cumsum(rng.normal(size=(draws, len(fractions))) * np.sqrt(steps), axis=1)
    z = scores / np.sqrt(np.asarray(fractions))
    hit = (np.abs(z) if sides == 2 else z) >= np.asarray(bounds)
    return float(np.mean(hit.any(axis=1)))


def holm_step(statistics: dict, rejected: dict, m: int, fractions: tuple, look: int, alpha: float, sides: int,
              spending: str = "obrien-fleming") -> None:
    """Holm's step-down at one look (Maurer & Bretz 2013): every hypothesis of `statistics` {name: z} not yet in
    `rejected` {name: look} is tested against its boundary at level α / (m − r), r the rejections so far; a
    rejection raises the others' level, and the look is tested again until nothing more falls (`rejected` updated).
    For `sides=1`, rejection is z ≥ c; for 2, |z| ≥ c."""
    while len(rejected) < m:
        c = boundaries(tuple(fractions), alpha / (m - len(rejected)), sides, spending)[look]
        new = [name for name, z in statistics.items() if name not in rejected and (abs(z) if sides == 2 else z) >= c]
        if not new:
            return
        rejected.update({name: look for name in new})


def holm_at_looks(statistics, fractions: tuple, alpha: float, sides: int, spending: str = "obrien-fleming"):
    """`holm_step` at every look over m hypotheses: `statistics[i]` is hypothesis i's z at each look it reached
    (a shorter list: it stopped there). Returns, per hypothesis, the look (0-based) at which it was rejected, or
    None."""
    rejected = {}
    for k in range(len(fractions)):
        holm_step({i: z[k] for i, z in enumerate(statistics) if len(z) > k}, rejected, len(statistics), fractions, k,
                  alpha, sides, spending)
    return [rejected.get(i) for i in range(len(statistics))]


__all__ = ["SPENDING", "boundaries", "crossing_probability", "fractions_of", "holm_at_looks", "holm_step", "spent"]
