"""curves.csv (one row per progress tick of `optima train`) and learning_curves.png drawn from it."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from optima.algos.plugin import CURVES


class CurveLog:
    """curves.csv: one row per progress tick, the source of the learning-curve plot."""

    COLUMNS = ("seconds", "samples", "generated", "updates", "version", "version_gap", "discarded", "success_rate",
               "crash_vehicle", "episode_return", "episodes") + CURVES

    def __init__(self, path: Path, keep: bool = False):
        """keep: a resumed run appends to the rows it has (when they have these columns)."""
        self.path = path
        if keep and path.is_file():
            with open(path, newline="") as f:
                if tuple(next(csv.reader(f), ())) == self.COLUMNS:
                    return
        with open(path, "w", newline="") as f:
            csv.writer(f).writerow(self.COLUMNS)

    def append(self, seconds: float, summary: dict[str, float]) -> None:
        with open(self.path, "a", newline="") as f:
            csv.writer(f).writerow([f"{seconds:.1f}"] + [summary[c] for c in self.COLUMNS[1:]])


def smooth(values: np.ndarray, weight: float = 0.9) -> np.ndarray:
    """TensorBoard-style exponential moving average, skipping NaN points."""
    out, last = np.full(len(values), np.nan), np.nan
    for i, v in enumerate(values):
        if np.isfinite(v):
            last = v if not np.isfinite(last) else weight * last + (1 - weight) * v
        out[i] = last
    return out


PANELS = (("success_rate", "success rate (last 50 episodes; the buffer's orange)"),
          ("crash_vehicle", "crash vehicle-steps per episode"),
          ("episode_return", "episode return per vehicle"),
          ("episode_cost", "episode cost (limit dashed)"), ("policy_loss", "policy loss"),
          ("critic_loss", "value / critic loss"), ("entropy", "policy entropy"),
          ("cost_multiplier", "cost multiplier (constraint; travel's green)"), ("approx_kl", "approximate KL per update"),
          ("clip_fraction", "clipped fraction of the ratio"), ("log_std", "policy log-std (mean)"),
          ("explained_variance", "critic explained variance (cost head orange, travel green)"),
          ("episode_travel", "travel steps per vehicle-episode (limit dashed)"))
COLUMNS = 4


def plot_curves(csv_path: Path, png_path: Path, title: str = "") -> None:
    """learning_curves.png: each panel smoothed, the raw points faint, samples consumed on the x-axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import EngFormatter

    with open(csv_path) as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return
    col = lambda name: np.array([float(r.get(name) or "nan") for r in rows])
    samples = col("samples")
    rows_of_panels = -(-len(PANELS) // COLUMNS)
    fig, axes = plt.subplots(rows_of_panels, COLUMNS, figsize=(17, 3.2 * rows_of_panels))
    for ax in axes.ravel()[len(PANELS):]:
        ax.set_visible(False)
    for ax, (name, label) in zip(axes.ravel(), PANELS):
        values = col(name)
        if not np.isfinite(values).any():  # e.g. DDPG has no entropy
            ax.text(0.5, 0.5, "not reported", transform=ax.transAxes, ha="center", color="gray")
            values = np.zeros_like(samples)
            ax.set_yticks([])
        ax.plot(samples, values, color="tab:blue", alpha=0.25, linewidth=0.8)
        ax.plot(samples, smooth(values), color="tab:blue", linewidth=1.8)
        for measure, limit in (("episode_cost", "cost_limit"), ("episode_travel", "travel_limit")):
            if name == measure and np.isfinite(col(limit)).any():
                ax.plot(samples, col(limit), color="tab:red", linestyle="--", linewidth=1.2)
        if name == "cost_multiplier" and np.isfinite(col("travel_multiplier")).any():
            ax.plot(samples, smooth(col("travel_multiplier")), color="tab:green", linewidth=1.5)
        if name == "success_rate" and np.isfinite(col("episode_success")).any():
            ax.plot(samples, smooth(col("episode_success")), color="tab:orange", linewidth=1.5)
        if name in ("episode_cost", "cost_multiplier"):
            started = np.isfinite(col("constraint_start"))  # NaN until the constraint acts
            if started.any():
                ax.axvline(samples[np.argmax(started)], color="gray", linestyle=":", linewidth=1.2)
        for head, color in (("cost_explained_variance", "tab:orange"), ("travel_explained_variance", "tab:green")):
            if name == "explained_variance" and np.isfinite(col(head)).any():
                ax.plot(samples, smooth(col(head)), color=color, linewidth=1.5)
        ax.set_title(label, fontsize=10)
        ax.xaxis.set_major_formatter(EngFormatter())
        ax.xaxis.set_major_locator(plt.MaxNLocator(5))
        ax.tick_params(labelsize=8)
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[len(PANELS) - COLUMNS:len(PANELS)]:
        ax.set_xlabel("training samples consumed (agent-steps)", fontsize=9)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(png_path, dpi=100)
    plt.close(fig)
