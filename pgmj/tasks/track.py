"""The tracks: a closed centreline with its Frenet errors, the lane's default loop, the race's generated
tracks, the f1tenth_racetracks CSV format, and the racing line.

`Track.frenet` gives the lane state (e_y, ė_y, e_ψ, ė_ψ) of a pose; `Track.nearest`
finds the nearest centreline sample, searching near the last answer first.
`peanut_centreline` is the default loop; `generated_centreline` a race track from a seed
(`pgmj.tasks.race` names the benchmark set); `Track.from_csv` reads a centreline with its
widths (``# x_m, y_m, w_tr_right_m, w_tr_left_m``); `racing_line` is the track's minimum-curvature line,
computed once. The paint that draws a track in the car's model is `pgmj.tasks.paint`'s.
"""

import functools
import math
import warnings
from pathlib import Path

import numpy as np

from pgmj.reference.vehicle import F1TENTH

FULL_LOCK_RADIUS = F1TENTH.wheelbase / math.tan(F1TENTH.steer_max)  # m: ρ = L / tan φ_max, about 0.74 m


class Track:
    """A closed lane centreline, sampled densely: arc length, heading, curvature,
    and the Frenet errors of a pose. Left of the centreline is e_y > 0."""

    def __init__(self, centreline, half_width, widths=None):
        points = np.asarray(centreline, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 2 or len(points) < 8:
            raise ValueError(f"centreline must be an (N, 2) array of at least 8 points, got shape {points.shape}")
        if not np.isfinite(points).all():
            bad = int(np.flatnonzero(~np.isfinite(points).all(axis=1))[0])
            raise ValueError(f"centreline point {bad} is not finite ({points[bad].tolist()}): every x and y must be a number")
        if not (math.isfinite(half_width) and half_width > 0):
            raise ValueError(f"lane_half_width must be a positive number, got {half_width!r}")
        self.points = points
        self.half_width = float(half_width)
        # (right, left) distance from the centreline to each edge, per sample; the lane's are its half-width
        self.widths = np.full((len(points), 2), self.half_width) if widths is None else np.asarray(widths, float)
        if self.widths.shape != (len(points), 2) or not (np.isfinite(self.widths).all() and (self.widths > 0).all()):
            raise ValueError(f"widths must be positive (N, 2) (right, left) per centreline point, got shape"
                             f" {self.widths.shape}" + ("" if self.widths.shape != (len(points), 2) else
                                                       f", {self.widths.min()!r} at the smallest"))
        seg = np.roll(points, -1, axis=0) - points
        self.seg_length = np.hypot(seg[:, 0], seg[:, 1])
        if np.any(self.seg_length <= 0):
            raise ValueError("centreline has repeated consecutive points")
        self.tangent = seg / self.seg_length[:, None]
        self.heading = np.arctan2(self.tangent[:, 1], self.tangent[:, 0])
        turn = np.angle(np.exp(1j * (np.roll(self.heading, -1) - self.heading)))
        self.curvature = turn / (0.5 * (self.seg_length + np.roll(self.seg_length, -1)))  # at segment ends
        self.length = float(self.seg_length.sum())
        self.arc = np.concatenate(([0.0], np.cumsum(self.seg_length)[:-1]))
        self.clearance = None  # `clearance(points, NEAR_GAP)`, looked up at the first windowed `nearest`
        # The per-step path (`nearest` with a hint, `frenet`) reads these: the coordinates wrapped by
        # 2·NEAR_GAP at both ends, so a window is a slice, and the segment tables as Python floats,
        # since numpy's per-call overhead on 2-vectors is most of the cost of a scalar formula.
        gap = self.NEAR_GAP
        wrapped = np.concatenate((points[-2 * gap:], points, points[:2 * gap])) if 4 * gap + 1 < len(points) else points
        self._wrapped_x, self._wrapped_y = wrapped[:, 0].copy(), wrapped[:, 1].copy()
        self._segments = list(zip(points[:, 0].tolist(), points[:, 1].tolist(), self.tangent[:, 0].tolist(),
                                  self.tangent[:, 1].tolist(), self.seg_length.tolist()))
        self._heading_list, self._curvature_list = self.heading.tolist(), self.curvature.tolist()
        self._arc_list = self.arc.tolist()
        problem = shape_problem(self.points, self.widths)
        if problem:
            raise ValueError(problem)
        tightest = float(np.abs(self.curvature).max())
        if tightest * FULL_LOCK_RADIUS > 1.0:
            warnings.warn(f"the centreline bends at a radius of {1 / tightest:.2f} m somewhere, tighter than the car's"
                          f" full-lock radius of {FULL_LOCK_RADIUS:.2f} m: no car can follow it there", stacklevel=2)

    def edge_lines(self) -> tuple:
        """The (left, right) edges as closed lines, each (N, 2) m: the centreline moved out by its widths."""
        normal = np.stack((-self.tangent[:, 1], self.tangent[:, 0]), axis=1)
        return self.points + self.widths[:, 1:] * normal, self.points - self.widths[:, :1] * normal

    NEAR_GAP = 64  # samples: `nearest` searches this far, plus its margin, around its hint

    def nearest(self, xy, hint=None):
        """Index of the centreline sample nearest xy (the first, on a tie). With `hint` (the answer for a
        nearby point, e.g. the last step's) only the samples within 2·NEAR_GAP of it are searched; that
        answer is kept when it lies within NEAR_GAP of the hint and xy is nearer to it than half its
        clearance (every sample NEAR_GAP or more away is then farther, by the triangle inequality), and
        otherwise the whole line is searched. The answer is the whole line's nearest either way."""
        n, gap = len(self.points), self.NEAR_GAP
        x, y = float(xy[0]), float(xy[1])
        if hint is not None and 4 * gap + 1 < n:
            if self.clearance is None:
                self.clearance = clearance(self.points, gap)
            # samples hint - 2·gap ... hint + 2·gap, a slice of the wrapped coordinates
            d2 = (self._wrapped_x[hint:hint + 4 * gap + 1] - x) ** 2 + (self._wrapped_y[hint:hint + 4 * gap + 1] - y) ** 2
            k = int(d2.argmin())
            i = (hint - 2 * gap + k) % n
            if abs(k - 2 * gap) <= gap and 4 * float(d2[k]) < float(self.clearance[i]) ** 2:
                return i
        d = xy - self.points
        return int(np.argmin(d[:, 0] ** 2 + d[:, 1] ** 2))

    def lateral_offset(self, xy, hint=None) -> tuple:
        """(e_y m, left positive; the nearest sample; the arc length m there) of a point: the offset from the nearer
        of the two segments meeting at the nearest sample, as `frenet`'s. `hint` as `nearest`'s."""
        i = self.nearest(xy, hint)
        x, y = float(xy[0]), float(xy[1])
        best = None
        for j in ((i - 1) % len(self._segments), i):
            px, py, tx, ty, length = self._segments[j]
            dx, dy = x - px, y - py
            along = min(max(dx * tx + dy * ty, 0.0), length)
            ox, oy = dx - along * tx, dy - along * ty
            dist = ox * ox + oy * oy
            if best is None or dist < best[0]:
                best = (dist, dy * tx - dx * ty, self._arc_list[j] + along)
        return best[1], i, best[2]

    def frenet(self, xy, velocity, yaw_rate, theta, nearest=None):
        """(e_y, ė_y, e_ψ, ė_ψ) of a point at xy moving with velocity, heading θ; also its arc length and
        the curvature there. `nearest`: `nearest(xy)`, when the caller has it already. Scalar arithmetic
        on the two segments that meet at the nearest sample."""
        i = self.nearest(xy) if nearest is None else nearest
        x, y = float(xy[0]), float(xy[1])
        segments = self._segments
        best = None
        for j in ((i - 1) % len(segments), i):  # the nearer of the two segments meeting at point i
            px, py, tx, ty, length = segments[j]
            dx, dy = x - px, y - py
            along = min(max(dx * tx + dy * ty, 0.0), length)
            ox, oy = dx - along * tx, dy - along * ty
            dist = ox * ox + oy * oy
            if best is None or dist < best[0]:
                best = (dist, j, along, dx, dy, tx, ty, length)
        _, j, along, dx, dy, tx, ty, length = best
        # heading and curvature blended along the segment (its heading is the chord's, at its middle),
        # so the errors and their rates are smooth across segment ends
        k0, k1 = self._curvature_list[j - 1], self._curvature_list[j]
        kappa = k0 + (k1 - k0) * along / length
        heading = self._heading_list[j] + (along - 0.5 * length) * kappa
        cos_h, sin_h = math.cos(heading), math.sin(heading)
        vx, vy = float(velocity[0]), float(velocity[1])
        e_y = dy * tx - dx * ty
        e_psi = math.remainder(theta - heading, 2 * math.pi)
        e_y_dot = vy * cos_h - vx * sin_h
        s_dot = (vx * cos_h + vy * sin_h) / (1.0 - kappa * e_y)
        return np.array((e_y, e_y_dot, e_psi, yaw_rate - kappa * s_dot)), self._arc_list[j] + along, kappa

    @classmethod
    def from_csv(cls, path) -> "Track":
        """A track from a centreline file in f1tenth_racetracks' format: one ``x_m, y_m, w_tr_right_m,
        w_tr_left_m`` row a sample, ``#`` comment lines, the line closing on itself (a last row repeating
        the first is dropped). `half_width` is the narrowest half-width anywhere."""
        rows = []
        for number, line in enumerate(Path(path).read_text().splitlines(), 1):
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            try:
                values = [float(v) for v in line.split(",")]
            except ValueError:
                raise ValueError(f"{path}:{number}: expected four numbers x_m, y_m, w_tr_right_m, w_tr_left_m,"
                                 f" got {line!r}") from None
            if len(values) != 4:
                raise ValueError(f"{path}:{number}: expected four numbers x_m, y_m, w_tr_right_m, w_tr_left_m,"
                                 f" got {len(values)}")
            if not all(math.isfinite(v) for v in values):
                raise ValueError(f"{path}:{number}: every value must be a finite number, got {line!r}")
            if min(values[2:]) <= 0:
                raise ValueError(f"{path}:{number}: the widths w_tr_right_m and w_tr_left_m must be positive, got"
                                 f" {values[2]!r} and {values[3]!r}")
            rows.append(values)
        table = np.array(rows, dtype=float).reshape(-1, 4)
        if len(table) > 1 and np.allclose(table[0, :2], table[-1, :2]):
            table = table[:-1]
        return cls(table[:, :2], float(table[:, 2:].min()) if len(table) else 1.0, widths=table[:, 2:])

    def csv_text(self) -> str:
        """The centreline and widths in the format `from_csv` reads (write it with an atomic writer, e.g.
        `pgmj.training.files.atomic_write_text`)."""
        lines = ["# x_m, y_m, w_tr_right_m, w_tr_left_m"]
        lines += [f"{x!r}, {y!r}, {right!r}, {left!r}" for (x, y), (right, left) in
                  zip(self.points.tolist(), self.widths.tolist())]
        return "\n".join(lines) + "\n"

    def curvature_ahead(self, arc, distances):
        """The centreline's curvature at arc + d for each look-ahead distance d (m), from the samples."""
        ahead = (arc + np.asarray(distances, float)) % self.length
        return self.curvature[np.searchsorted(self.arc, ahead, side="right") - 1]

    def pose_at(self, arc):
        """(x, y, heading, curvature) of the centreline at arc length `arc`."""
        arc = arc % self.length
        j = int(np.searchsorted(self.arc, arc, side="right") - 1)
        along = arc - self.arc[j]
        x, y = self.points[j] + along * self.tangent[j]
        return float(x), float(y), float(self.heading[j]), float(self.curvature[j])


def peanut_centreline(radius=4.0, pinch=0.35, samples=2000):
    """The default lane: the polar curve r = R(1 + b cos 2t), a loop that turns left at
    its lobes and right at its waist when b > 0.2 (radii ≈ 0.66R and 0.56R at b = 0.35)."""
    if not (math.isfinite(radius) and radius > 0 and 0 <= pinch < 1):
        raise ValueError(f"track_radius must be positive and track_pinch in [0, 1), got {radius!r}, {pinch!r}")
    t = np.linspace(0.0, 2 * math.pi, samples, endpoint=False)
    r = radius * (1 + pinch * np.cos(2 * t))
    return np.stack((r * np.cos(t), r * np.sin(t)), axis=1)


RACE_HALF_WIDTH = 1.1  # m: an F1TENTH track's half-width
RACE_RADII = (1.2, 2.5)  # m: the tightest bend's centreline radius, drawn per track (the inner edge ≥ 0.1 m)
RACE_MEAN_RADIUS = (7.0, 11.0)  # m: the polar curve's mean radius, drawn per track (laps of about 45-75 m)
RACE_HARMONICS = np.arange(2, 7)
RACE_SPACING = 0.05  # m between centreline samples


def _polar(t, base, scale, amplitude, phase):
    """r(t) = R̄(1 + λ Σₖ aₖ cos(k t + φₖ)) and its first two derivatives in t."""
    angle = RACE_HARMONICS[:, None] * t[None, :] + phase[:, None]
    k, a = RACE_HARMONICS[:, None], scale * amplitude[:, None]
    return (base * (1 + (a * np.cos(angle)).sum(0)), -base * (a * k * np.sin(angle)).sum(0),
            -base * (a * k * k * np.cos(angle)).sum(0))


def _polar_radius_of_curvature(t, *shape):
    """1/|κ| of a polar curve: κ = (r² + 2r′² − r r″)/(r² + r′²)^{3/2}."""
    r, dr, ddr = _polar(t, *shape)
    return (r * r + dr * dr) ** 1.5 / np.maximum(np.abs(r * r + 2 * dr * dr - r * ddr), 1e-12)


def _edges_apart(points, half_width) -> bool:
    """Whether parts of a closed line farther apart along it than a U-turn keep their edges ≥ 0.5 m apart."""
    closed = np.vstack((points, points[:1]))
    arc = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(closed, axis=0).T))))
    length = arc[-1]
    pick = np.minimum(np.searchsorted(arc[:-1], np.arange(0.0, length, 0.5)), len(points) - 1)  # every ~0.5 m
    coarse, along = points[pick], arc[pick]
    apart = np.abs(along[:, None] - along[None, :])
    apart = np.minimum(apart, length - apart)
    d = np.hypot(*(coarse[:, None, :] - coarse[None, :, :]).transpose(2, 0, 1))
    return bool(np.all(d[apart > 2 * math.pi * half_width] >= 2 * half_width + 0.5))


@functools.lru_cache(maxsize=32)
def generated_centreline(seed: int, half_width: float = RACE_HALF_WIDTH, spacing: float = RACE_SPACING):
    """A closed, smooth race track from `seed`: a polar curve r(t) = R̄(1 + λ Σₖ₌₂⁶ aₖ cos(k t + φₖ)) (simple
    since r > 0), its shape (aₖ ~ U(0, 1)/k, φₖ ~ U(0, 2π), R̄ ~ U(7, 11) m) drawn from the seed and its
    amplitude λ set by bisection so that its tightest bend has the drawn radius (U(1.2, 2.5) m), or less
    where the track would come within 0.5 m of itself; resampled every `spacing` m of arc. (N, 2) points."""
    rng = np.random.default_rng(seed)
    base = rng.uniform(*RACE_MEAN_RADIUS)
    amplitude = rng.uniform(0.0, 1.0, len(RACE_HARMONICS)) / RACE_HARMONICS
    phase = rng.uniform(0.0, 2 * math.pi, len(RACE_HARMONICS))
    target = rng.uniform(*RACE_RADII)
    t = np.linspace(0.0, 2 * math.pi, 8000, endpoint=False)

    def points_of(scale):
        r = _polar(t, base, scale, amplitude, phase)[0]
        return np.stack((r * np.cos(t), r * np.sin(t)), axis=1)

    def feasible(scale):
        r = _polar(t, base, scale, amplitude, phase)[0]
        tight = _polar_radius_of_curvature(t, base, scale, amplitude, phase).min()
        return r.min() > 0.3 * base and tight >= target and _edges_apart(points_of(scale), half_width)

    low, high = 0.0, 1.0 / max(float(amplitude.sum()), 1e-9)  # r > 0 for any λ below 1/Σaₖ
    for _ in range(40):
        middle = 0.5 * (low + high)
        low, high = (middle, high) if feasible(middle) else (low, middle)
    dense = points_of(low)
    closed = np.vstack((dense, dense[:1]))
    arc = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(closed, axis=0).T))))
    samples = np.linspace(0.0, arc[-1], max(8, round(arc[-1] / spacing)), endpoint=False)  # closes evenly
    out = np.stack((np.interp(samples, arc, closed[:, 0]), np.interp(samples, arc, closed[:, 1])), axis=1)
    out.flags.writeable = False  # cached: shared by every task on this track
    return out


def shape_problem(points, widths) -> str | None:
    """Why a closed centreline with (right, left) `widths` is no track, in one sentence, or None: the line
    crosses itself, or the edges of two parts that are apart along it overlap (nearer than their widths)."""
    return _shape_problem(np.ascontiguousarray(points, float).tobytes(), np.ascontiguousarray(widths, float).tobytes(),
                          len(points))


@functools.lru_cache(maxsize=64)
def _shape_problem(point_bytes: bytes, width_bytes: bytes, n: int) -> str | None:
    points = np.frombuffer(point_bytes).reshape(n, 2)
    widths = np.frombuffer(width_bytes).reshape(n, 2)
    closed = np.vstack((points, points[:1]))
    arc = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(closed, axis=0).T))))
    length = arc[-1]
    step = max(0.25, length / 1000)  # m: every ~0.25 m, at most 1000 samples
    pick = np.unique(np.minimum(np.searchsorted(arc[:-1], np.arange(0.0, length, step)), n - 1))
    coarse, along, room = points[pick], arc[pick], widths[pick]
    m = len(coarse)
    # self-intersection: any two non-adjacent segments of the coarse line that cross
    a, b = coarse, np.roll(coarse, -1, axis=0)
    for start in range(0, m, 256):
        rows = np.arange(start, min(start + 256, m))
        p, r = a[rows, None, :], (b - a)[rows, None, :]
        q, t = a[None, :, :], (b - a)[None, :, :]
        cross = lambda u, v: u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]  # noqa: E731
        denominator = cross(r, t)
        with np.errstate(divide="ignore", invalid="ignore"):
            u = cross(q - p, t) / denominator
            v = cross(q - p, r) / denominator
        apart = np.abs(rows[:, None] - np.arange(m)[None, :])
        hits = (np.minimum(apart, m - apart) > 1) & (denominator != 0) & (u > 0) & (u < 1) & (v > 0) & (v < 1)
        if hits.any():
            i = int(rows[np.argwhere(hits)[0][0]])
            return (f"the track's centreline crosses itself (near ({coarse[i, 0]:.2f}, {coarse[i, 1]:.2f}) m, "
                    f"{along[i]:.1f} m along it)")
    # overlapping edges: two parts farther apart along the line than a U-turn within its widths, nearer than the
    # sum of the widths that face each other
    tangent = b - np.roll(coarse, 1, axis=0)
    normal = np.stack((-tangent[:, 1], tangent[:, 0]), axis=1) / np.hypot(*tangent.T)[:, None]
    separation = np.abs(along[:, None] - along[None, :])
    separation = np.minimum(separation, length - separation)
    offset = coarse[None, :, :] - coarse[:, None, :]  # [i, j]: j seen from i
    distance = np.hypot(offset[..., 0], offset[..., 1])
    j_left_of_i = (offset * normal[:, None, :]).sum(-1) > 0
    facing_i = np.where(j_left_of_i, room[:, None, 1], room[:, None, 0])
    facing_j = np.where(j_left_of_i.T, room[None, :, 1], room[None, :, 0])  # i left of j: j's left width faces it
    reach = facing_i + facing_j
    overlap = (separation > math.pi * reach) & (distance < reach)
    if overlap.any():
        i, j = np.argwhere(overlap)[0]
        return (f"the track's edges overlap: the parts {along[i]:.1f} m and {along[j]:.1f} m along the centreline are"
                f" {distance[i, j]:.2f} m apart, less than their widths ({reach[i, j]:.2f} m)")
    return None


RACING_LINE_MARGIN = 0.3  # m between the car's side and an edge on the racing line: room for tracking error and yaw


def racing_line(track: Track, margin=RACING_LINE_MARGIN):
    """The track's minimum-curvature racing line (`pgmj.reference.racing_line.RacingLine`), the car's half-width
    and `margin` inside both edges, through the start (where the race starts the car): the line the racing-line
    follower drives (`pgmj.drivers.racing_line`) and the renders draw. Computed once a track (about 0.5-1 s)."""
    return _racing_line(track, F1TENTH.body_width / 2 + float(margin))


@functools.lru_cache(maxsize=64)
def _racing_line(track: Track, keep_in: float):
    from pgmj.reference.racing_line import minimum_curvature_line

    return minimum_curvature_line(track.points, track.widths, keep_in, through_start=True)


def clearance(points: np.ndarray, gap: int) -> np.ndarray:
    """For each sample of a closed line, the distance to the nearest sample at least `gap` samples away
    along it. O(n²), so computed once per line: every lane task on the same track shares it."""
    return _clearance(points.tobytes(), points.shape, gap)


@functools.lru_cache(maxsize=8)
def _clearance(data: bytes, shape: tuple, gap: int) -> np.ndarray:
    points = np.frombuffer(data, dtype=np.float64).reshape(shape)
    n = len(points)
    out = np.empty(n)
    index = np.arange(n)
    for start in range(0, n, 256):
        rows = index[start:start + 256]
        apart = np.abs(rows[:, None] - index[None, :])
        apart = np.minimum(apart, n - apart)
        d2 = ((points[rows, None, :] - points[None, :, :]) ** 2).sum(axis=2)
        d2[apart < gap] = np.inf
        out[rows] = np.sqrt(d2.min(axis=1))
    out.flags.writeable = False  # shared between tracks
    return out
