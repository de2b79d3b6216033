"""Matplotlib figures drawn off-screen, without pyplot: no process-wide backend switch (``matplotlib.use``),
no global figure list to close. Used by the plots of compare, the checks and the study."""


def subplots(*args, figsize=None, dpi=None, **kwargs):
    """Like ``pyplot.subplots``: (figure, axes) on an Agg canvas; ``figure.savefig`` writes it."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=figsize, dpi=dpi)
    FigureCanvasAgg(figure)
    return figure, figure.subplots(*args, **kwargs)


def png(figure) -> bytes:
    """The figure as PNG bytes (the caller writes them atomically: `pgmj.training.files.atomic_write_bytes`)."""
    import io

    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    return buffer.getvalue()


def forest(rows, margins, title: str, unit: str = "episodes"):
    """A forest plot: `rows` [(label, [(look label, estimate, low, high), ...])], each look's interval a line with
    its estimate a dot, one row an agent, the looks stacked within it; `margins` {label: m}, drawn ±m beside each
    row (a dashed bracket); 0 a vertical line."""
    import math

    height = 0.5 + 0.32 * sum(max(1, len(looks)) for _, looks in rows)
    figure, ax = subplots(figsize=(8.5, max(2.0, height)), dpi=100)
    y, ticks, labels = 0.0, [], []
    colours = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd")
    finite = [v for _, looks in rows for _, e, lo, hi in looks for v in (e, lo, hi) if math.isfinite(v)]
    finite += [s * m for m in margins.values() if math.isfinite(m) for s in (-1, 1)]
    span = (min(finite), max(finite)) if finite else (-1.0, 1.0)
    pad = 0.08 * (span[1] - span[0] or 1.0)
    left, right = span[0] - pad, span[1] + pad
    for label, looks in rows:
        top = y
        for k, (look, estimate, low, high) in enumerate(looks):
            colour = colours[k % len(colours)]
            ax.plot([max(low, left), min(high, right)], [y, y], color=colour, lw=2,
                    label=look if label == rows[0][0] else None)
            if math.isfinite(estimate):
                ax.plot([estimate], [y], "o", color=colour, ms=4)
            y += 1
        margin = margins.get(label, math.nan)
        if math.isfinite(margin):
            for side in (-margin, margin):
                ax.plot([side, side], [top - 0.4, y - 0.6], color="grey", ls="--", lw=1)
        ticks.append((top + y - 1) / 2)
        labels.append(label)
        y += 0.6
    ax.axvline(0.0, color="black", lw=0.8)
    ax.set_xlim(left, right)
    ax.set_yticks(ticks)
    ax.set_yticklabels(labels, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel(unit, fontsize=9)
    ax.set_title(title, fontsize=10)
    if rows and rows[0][1]:
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    figure.tight_layout()
    return figure


def heat_maps(panels, title: str, vmin: float = 0.0, vmax: float = 1.0, label: str = "fraction"):
    """Heat maps side by side: `panels` [(panel title, row labels, column labels, matrix, cell texts)], each
    cell coloured by its value (NaN blank) and written with its text."""
    import numpy as np

    figure, axes = subplots(1, max(1, len(panels)), figsize=(3.8 * max(1, len(panels)), 3.2), dpi=100,
                            squeeze=False, gridspec_kw={"wspace": 0.45})
    image = None
    for k, (ax, (name, row_labels, column_labels, matrix, texts)) in enumerate(zip(axes[0], panels)):
        matrix = np.asarray(matrix, dtype=float)
        image = ax.imshow(np.ma.masked_invalid(matrix), cmap="viridis", vmin=vmin, vmax=vmax)
        ax.set_xticks(range(len(column_labels)))
        ax.set_xticklabels(column_labels, fontsize=8)
        ax.set_yticks(range(len(row_labels)))
        ax.set_yticklabels(row_labels, fontsize=8)
        ax.set_xlabel("evaluated on", fontsize=8)
        if k == 0:
            ax.set_ylabel("trained on", fontsize=8)
        ax.set_title(name, fontsize=9)
        for i in range(matrix.shape[0]):
            for j in range(matrix.shape[1]):
                ax.text(j, i, texts[i][j], ha="center", va="center", fontsize=7,
                        color="white" if not matrix[i, j] > 0.6 * vmax else "black")
    if image is not None:
        figure.colorbar(image, ax=list(axes[0]), shrink=0.8, label=label)
    figure.suptitle(title, fontsize=10)
    return figure


def lap_times(tracks, drivers, floors, title: str):
    """Lap times against the floor: `tracks` names, `drivers` {driver: [lap time per track (s) or None]},
    `floors` [the floor per track (s)]; bars a driver, the floor a black tick on each track."""
    import numpy as np

    figure, ax = subplots(figsize=(max(4.0, 1.4 * len(tracks) + 1.5), 3.0), dpi=100)
    width = 0.8 / max(1, len(drivers))
    x = np.arange(len(tracks))
    for k, (driver, times) in enumerate(drivers.items()):
        heights = [np.nan if t is None else t for t in times]
        ax.bar(x + (k - (len(drivers) - 1) / 2) * width, heights, width, label=driver)
    for i, floor in enumerate(floors):
        if floor is not None:
            ax.plot([i - 0.45, i + 0.45], [floor, floor], color="black", lw=2, label="floor" if i == 0 else None)
    ax.set_xticks(x)
    ax.set_xticklabels(tracks, fontsize=8)
    ax.set_ylabel("lap time (s)", fontsize=9)
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7)
    figure.tight_layout()
    return figure


def laps_on_track(centreline, half_width, laps, title: str, racing_line=None):
    """A track map: the centreline (dotted) and both edges (`centreline` (n, 2) m; `half_width` m, per point (n,),
    or (right, left) per point (n, 2)), the `racing_line` (m, 2) m where given (green, as the renders draw it), and
    each lap's path {label: (k, 2) xy} drawn over it, its start a dot."""
    import numpy as np

    from pgmj.rendering.track_view import RACING_LINE_RGBA

    points = np.asarray(centreline, dtype=float)
    tangent = np.roll(points, -1, axis=0) - np.roll(points, 1, axis=0)  # closed: the first point's neighbours wrap
    normal = np.stack((-tangent[:, 1], tangent[:, 0]), axis=1) / np.linalg.norm(tangent, axis=1, keepdims=True)
    widths = np.asarray(half_width, dtype=float)
    widths = np.broadcast_to(widths.reshape(-1, 1) if widths.ndim == 1 else widths, (len(points), 2))
    closed = lambda line: np.vstack((line, line[:1]))  # noqa: E731
    figure, ax = subplots(figsize=(5.0, 5.0), dpi=100)
    ax.plot(*closed(points).T, color="grey", lw=0.8, ls=":")
    for edge in (points - widths[:, :1] * normal, points + widths[:, 1:] * normal):
        ax.plot(*closed(edge).T, color="black", lw=1)
    if racing_line is not None:
        ax.plot(*closed(np.asarray(racing_line, dtype=float)).T, color=RACING_LINE_RGBA[:3], lw=1.0, alpha=0.8,
                label="racing line")
    for label, path in laps.items():
        path = np.asarray(path, dtype=float)
        (drawn,) = ax.plot(*path.T, lw=1.2, label=label)
        ax.plot(*path[0], "o", color=drawn.get_color(), ms=3)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)", fontsize=8)
    ax.set_ylabel("y (m)", fontsize=8)
    ax.set_title(title, fontsize=10)
    if laps or racing_line is not None:
        ax.legend(fontsize=7)
    return figure


def counts_beside_controls(groups, title: str, label: str = "kept the lane"):
    """Horizontal bars of counts as fractions with their intervals: `groups` [(group title, [(label, k, n, low,
    high, is_control), ...])], one panel a group; the controls drawn grey beside the policies."""
    figure, axes = subplots(1, max(1, len(groups)), figsize=(4.2 * max(1, len(groups)),
                                                            0.6 + 0.3 * max([len(g[1]) for g in groups] or [1])),
                            dpi=100, squeeze=False)
    for ax, (name, bars) in zip(axes[0], groups):
        for y, (text, kept, n, low, high, control) in enumerate(bars):
            fraction = kept / n if n else 0.0
            ax.barh(y, fraction, color="#bbbbbb" if control else "#1f77b4")
            ax.plot([low, high], [y, y], color="black", lw=1)
            ax.text(1.02, y, f"{kept}/{n}", va="center", fontsize=7)
        ax.set_yticks(range(len(bars)))
        ax.set_yticklabels([b[0] for b in bars], fontsize=7)
        ax.invert_yaxis()
        ax.set_xlim(0, 1.15)
        ax.set_xlabel(f"fraction {label} (Wilson 95% CI)", fontsize=8)
        ax.set_title(name, fontsize=9)
    figure.suptitle(title, fontsize=10)
    figure.tight_layout()
    return figure
