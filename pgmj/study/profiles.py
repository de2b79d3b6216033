"""Performance profiles of episodes to solve (`pgmj.training.stats.performance_profile`): one panel an
agent, MuJoCo's and Gym's seeds as two curves with their stratified-bootstrap 95% bands."""

import numpy as np


def plot(arms, cap: int, path, title: str):
    """`arms`: {agent: {label: episodes to solve per seed (None: unsolved)}}; writes the PNG at `path`."""
    from pgmj.rendering.figures import subplots
    from pgmj.training.stats import at_cap, performance_profile

    agents = list(arms)
    columns = min(4, len(agents))
    rows = -(-len(agents) // columns)
    figure, axes = subplots(rows, columns, figsize=(3.2 * columns, 2.6 * rows), dpi=100, squeeze=False)
    taus = np.linspace(0, cap, 201)
    for k, agent in enumerate(agents):
        ax = axes[k // columns][k % columns]
        for label, raw in arms[agent].items():
            values, censored = at_cap(raw, cap)
            fraction, low, high = performance_profile([np.where(censored, np.inf, values)], taus)
            ax.step(taus, fraction, where="post", label=f"{label} ({int((~censored).sum())}/{len(values)})")
            ax.fill_between(taus, low, high, step="post", alpha=0.2)
        ax.set_title(agent, fontsize=9)
        ax.set_ylim(0, 1.02)
        ax.set_xlabel("episodes τ", fontsize=8)
        ax.set_ylabel("fraction solved by τ", fontsize=8)
        ax.legend(fontsize=7, loc="lower right")
    for k in range(len(agents), rows * columns):
        axes[k // columns][k % columns].set_visible(False)
    figure.suptitle(title, fontsize=10)
    figure.tight_layout()
    import io

    from pgmj.training.files import atomic_write_bytes

    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    atomic_write_bytes(path, buffer.getvalue())
    return path
