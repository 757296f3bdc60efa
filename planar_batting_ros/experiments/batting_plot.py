"""The experiment's figure: goal passes against delta per strategy, beside the paper's Table I.

Plotting lives outside the core; this reads finished counts only.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402


def plot_table(counts: dict[str, np.ndarray], deltas, paper: dict[str, tuple], path: Path,
               caption: str = "") -> None:
    """One panel per strategy: our sums over trials (solid, with the 95 % interval of the sum
    from the per-trial spread) and the paper's (dashed, scaled to our number of trials)."""
    names = list(counts)
    columns = min(5, len(names))
    rows = -(-len(names) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(3.2 * columns, 2.8 * rows), sharex=True,
                             sharey=True, squeeze=False)
    deltas = np.asarray(deltas)
    for ax, name in zip(axes.ravel(), names):
        c = counts[name]
        n = len(c)
        total = c.sum(axis=0)
        spread = 1.96 * c.std(axis=0, ddof=1) * np.sqrt(n) if n > 1 else np.zeros(len(total))
        ax.fill_between(deltas, total - spread, total + spread, color="tab:blue", alpha=0.2)
        ax.plot(deltas, total, "o-", color="tab:blue", ms=3, label=f"ours ({n} trials)")
        if name in paper:
            ax.plot(deltas, np.asarray(paper[name]) * n / 10.0, "s--", color="tab:red", ms=3,
                    label="paper" + (f" x {n / 10:g}" if n != 10 else ""))
        ax.set_title(name)
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[len(names):]:
        ax.axis("off")
    for ax in axes[-1]:
        ax.set_xlabel("delta [m]")
    for ax in axes[:, 0]:
        ax.set_ylabel("goal passes")
    axes.ravel()[0].legend(fontsize=7)
    if caption:
        fig.suptitle(caption, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
