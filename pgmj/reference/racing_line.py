"""The minimum-curvature racing line of a closed track, kept inside its edges.

The line is the centreline moved sideways by α(s) along its left normal, with
|α| bounded by each edge's distance less the car's half-width and a margin (Heilmeier et al. 2019,
Vehicle System Dynamics; TUMFTM's global_racetrajectory_optimization). Its curvature, linearised in α about
the centreline (κ the centreline's), is

    κ_line ≈ κ + κ²·α + α″

(an offset curve c + α·n: κ/(1 − κα) to first order, plus the offset's own bending), and the line minimises
∫κ_line² ds: a bounded linear least-squares problem (`scipy.optimize.lsq_linear`, sparse). On a circle it
moves to the outer edge, whose radius is largest; in a chicane it straightens across the width. The line
returned is re-measured: its own points, evenly resampled, and the curvature of those points, so a lap
time computed on it is a lap time on a line that really lies inside the edges.

| function               | returns                                                                                 |
|------------------------|-----------------------------------------------------------------------------------------|
| `resample_closed`      | a closed polyline's points every ~`spacing` m of arc, and its widths interpolated        |
| `closed_curvature`     | the signed curvature (1/m, left positive) of evenly spaced closed points                 |
| `minimum_curvature_line` | `RacingLine`: points, arc spacing, curvature, and the offsets α from the centreline   |
"""

import dataclasses
import math

import numpy as np

LINE_SPACING = 0.1  # m between the line's samples: a tenth of the tightest benchmark bend's radius
OPTIMISER_SPACING = 0.25  # m between the offsets the optimiser moves (the line is then a spline through them)
REFINEMENTS = 60  # evaluations of the exact curvature's least squares after the linearised first guess
CURVATURE_SMOOTHING = 0.5  # m: the centreline's curvature is averaged over this much arc (real maps are noisy)


@dataclasses.dataclass(frozen=True)
class RacingLine:
    """A closed line sampled every `spacing` m: `points` (N, 2), `curvature` (N,) 1/m, `offset` (N,) m from the
    centreline along its left normal (at the centreline's own resampled points)."""

    points: np.ndarray
    spacing: float
    curvature: np.ndarray
    offset: np.ndarray

    @property
    def length(self) -> float:
        return self.spacing * len(self.points)


def _arc(points) -> np.ndarray:
    closed = np.vstack((points, points[:1]))
    return np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(closed, axis=0).T))))


def resample_closed(points, spacing, widths=None) -> tuple:
    """(points (M, 2), widths (M, 2) or None): the closed polyline `points` resampled every `length / M` m, M the
    nearest whole number of `spacing`s (so the last sample meets the first evenly); `widths` linear in arc."""
    points = np.asarray(points, float)
    arc = _arc(points)
    count = max(8, round(arc[-1] / spacing))
    at = np.linspace(0.0, arc[-1], count, endpoint=False)
    closed = np.vstack((points, points[:1]))
    out = np.stack([np.interp(at, arc, closed[:, k]) for k in range(2)], axis=1)
    if widths is None:
        return out, None
    widths = np.asarray(widths, float)
    closed_w = np.vstack((widths, widths[:1]))
    return out, np.stack([np.interp(at, arc, closed_w[:, k]) for k in range(2)], axis=1)


def closed_curvature(points, spacing) -> np.ndarray:
    """κ at each of evenly spaced closed `points` (1/m, left positive): the turn of the heading between the
    segments that meet there, over `spacing`."""
    segment = np.roll(points, -1, axis=0) - points
    heading = np.arctan2(segment[:, 1], segment[:, 0])
    turn = np.angle(np.exp(1j * (heading - np.roll(heading, 1))))
    return turn / spacing


def menger_curvature(points) -> np.ndarray:
    """κ at each of closed `points` (1/m, left positive), unevenly spaced or not: the circle through it and its
    two neighbours, 2·(b − a) × (c − b) / (|b − a|·|c − b|·|c − a|)."""
    before, after = np.roll(points, 1, axis=0), np.roll(points, -1, axis=0)
    u, v, w = points - before, after - points, after - before
    cross = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
    return 2.0 * cross / (np.hypot(*u.T) * np.hypot(*v.T) * np.hypot(*w.T))


def _smooth(values, window) -> np.ndarray:
    """A circular moving average over `window` samples (odd; 1: unchanged)."""
    if window <= 1:
        return values
    kernel = np.ones(window) / window
    half = window // 2
    return np.convolve(np.concatenate((values[-half:], values, values[:half])), kernel, mode="valid")


def bounded_least_squares(design, target, low, high, iterations=500, tolerance=1e-10) -> np.ndarray:
    """argmin ½‖A·x − b‖² over low ≤ x ≤ high, for a sparse A: Bertsekas' projected Newton (a Newton step on the
    variables off their bounds, a gradient step on the others, backtracked along the projection until the
    cost falls by Armijo's rule), from the clipped zero. scipy's `lsq_linear` stalls here (trf) or takes
    minutes (bvls)."""
    from scipy.sparse.linalg import spsolve

    hessian = (design.T @ design).tocsc()
    linear = -(design.T @ target)
    cost = lambda x: 0.5 * float(x @ (hessian @ x)) + float(linear @ x)  # noqa: E731
    x = np.clip(np.zeros(len(low)), low, high)
    value = cost(x)
    for _ in range(iterations):
        gradient = hessian @ x + linear
        bound = ((x <= low) & (gradient > 0)) | ((x >= high) & (gradient < 0))
        if np.abs(np.where(bound, 0.0, gradient)).max() < tolerance:
            break
        free = np.flatnonzero(~bound)
        direction = np.where(bound, -gradient, 0.0)
        direction[free] = spsolve(hessian[free][:, free].tocsc(), -gradient[free])
        step = 1.0
        while step > 1e-12:
            trial = np.clip(x + step * direction, low, high)
            trial_value = cost(trial)
            if trial_value <= value + 1e-4 * float(gradient @ (trial - x)):
                break
            step *= 0.5
        if value - trial_value < 1e-15 * max(1.0, abs(value)):
            x, value = trial, min(trial_value, value)
            break
        x, value = trial, trial_value
    return x


def _line_curvature_residuals(points, normal):
    """α ↦ κ_i·√ds_i of the line c + α·n (Menger curvature, ds the mean of the two segments at each point):
    the residuals whose squares sum to ∫κ² ds."""
    def residuals(offset):
        line = points + offset[:, None] * normal
        gap = np.hypot(*(line - np.roll(line, 1, axis=0)).T)
        return menger_curvature(line) * np.sqrt(0.5 * (gap + np.roll(gap, -1)))
    return residuals


def minimum_curvature_line(centreline, widths, keep_in, spacing=LINE_SPACING, through_start=False) -> RacingLine:
    """The minimum-curvature line of the closed `centreline` (N, 2), whose edges lie `widths` (N, 2) (right, left)
    m from it, the line staying `keep_in` m (the car's half-width and a margin) inside both edges; resampled
    every ~`spacing` m by a periodic cubic spline. Where a stretch is narrower than 2·`keep_in` the line keeps
    to the middle of what room there is. `through_start`: the line passes through the centreline's first point
    (where a race starts), so that a car starting there is on it."""
    from scipy import sparse
    from scipy.interpolate import CubicSpline
    from scipy.optimize import least_squares

    points, room = resample_closed(centreline, OPTIMISER_SPACING, widths)
    n = len(points)
    h = _arc(points)[-1] / n
    kappa = _smooth(closed_curvature(points, h), max(1, int(round(CURVATURE_SMOOTHING / h)) | 1))
    tangent = np.roll(points, -1, axis=0) - np.roll(points, 1, axis=0)
    tangent /= np.hypot(tangent[:, 0], tangent[:, 1])[:, None]
    normal = np.stack((-tangent[:, 1], tangent[:, 0]), axis=1)  # left
    low, high = -(room[:, 0] - keep_in), room[:, 1] - keep_in
    squeezed = low >= high  # narrower than the car and its margins: the middle of the room
    middle = 0.5 * (room[:, 1] - room[:, 0])
    low, high = np.where(squeezed, middle - 1e-6, low), np.where(squeezed, middle + 1e-6, high)
    if through_start:
        low[0], high[0] = -1e-6, 1e-6
    index = np.arange(n)
    # the first guess: the problem linearised about the centreline, κ_line ≈ κ + κ²·α + α″
    second = sparse.csr_matrix((np.tile([1.0, -2.0, 1.0], n) / h ** 2,
                                (np.repeat(index, 3), np.stack(((index - 1) % n, index, (index + 1) % n), 1).ravel())),
                               shape=(n, n))
    design = (math.sqrt(h) * (sparse.diags(kappa ** 2) + second)).tocsc()
    guess = bounded_least_squares(design, -math.sqrt(h) * kappa, low, high)
    # then the line's own curvature, each residual touching the offsets of its point and two neighbours
    pattern = sparse.csr_matrix((np.ones(5 * n), (np.repeat(index, 5),
                                                  ((index[:, None] + np.arange(-2, 3)) % n).ravel())), shape=(n, n))
    solution = least_squares(_line_curvature_residuals(points, normal), np.clip(guess, low + 1e-9, high - 1e-9),
                             bounds=(low, high), jac_sparsity=pattern, method="trf", xtol=1e-8, ftol=1e-8,
                             max_nfev=REFINEMENTS)
    offset = solution.x
    line = points + offset[:, None] * normal
    closed = np.vstack((line, line[:1]))
    spline = CubicSpline(_arc(line), closed, bc_type="periodic")
    length = _arc(line)[-1]
    count = max(8, round(length / spacing))
    resampled = spline(np.linspace(0.0, length, count, endpoint=False))
    step = _arc(resampled)[-1] / count
    return RacingLine(points=resampled, spacing=step, curvature=menger_curvature(resampled), offset=offset)
