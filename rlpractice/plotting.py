"""Figures shared by the chapters: learning curves over seeds, and saving figures.

Runs rarely share x values (episodes end at different environment steps), so every curve is
interpolated onto a common grid before the mean and the band are taken.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

Run = tuple[np.ndarray, np.ndarray] | np.ndarray


def moving_average(y: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over up to `window` points (shorter at the start, same length as `y`)."""
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    y = np.asarray(y, dtype=float)
    csum = np.cumsum(np.insert(y, 0, 0.0))
    idx = np.arange(1, len(y) + 1)
    lo = np.maximum(idx - window, 0)
    return (csum[idx] - csum[lo]) / (idx - lo)


def _as_xy(run: Run) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(run, tuple):
        x, y = (np.asarray(v, dtype=float) for v in run)
    else:
        y = np.asarray(run, dtype=float)
        x = np.arange(len(y), dtype=float)
    if x.shape != y.shape or x.ndim != 1 or len(x) == 0:
        raise ValueError(
            f"a run needs equal-length 1-D x and y, got shapes {x.shape} and {y.shape}"
        )
    return x, y


def curve_band(
    runs: Sequence[Run], *, band: str = "minmax", smooth: int = 1, points: int = 200
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Mean curve and band over runs, on a grid spanning the x range that all runs cover.

    `band` is "minmax" (the whole spread) or "iqr" (25th-75th percentiles). Returns
    (grid, mean, low, high), each of shape (points,).
    """
    if band not in ("minmax", "iqr"):
        raise ValueError(f"band must be 'minmax' or 'iqr', got {band!r}")
    if len(runs) == 0:
        raise ValueError("curve_band needs at least one run")
    xys = [_as_xy(r) for r in runs]
    start = max(x[0] for x, _ in xys)
    stop = min(x[-1] for x, _ in xys)
    grid = np.linspace(start, stop, points) if stop > start else np.array([start])
    ys = np.stack([np.interp(grid, x, moving_average(y, smooth)) for x, y in xys])
    if band == "minmax":
        low, high = ys.min(axis=0), ys.max(axis=0)
    else:
        low, high = np.percentile(ys, [25, 75], axis=0)
    return grid, ys.mean(axis=0), low, high


def plot_learning_curves(
    curves: Mapping[str, Sequence[Run]],
    *,
    ax=None,
    band: str = "minmax",
    smooth: int = 1,
    xlabel: str = "environment steps",
    ylabel: str = "episode return",
    title: str | None = None,
):
    """One line per label: the mean over its runs, shaded by the band across runs.

    `curves` maps a label to a list of runs, each `(x, y)` arrays or just `y` (x = index).
    Returns the matplotlib Axes.
    """
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(7, 4))
    for label, runs in curves.items():
        grid, mean, low, high = curve_band(runs, band=band, smooth=smooth)
        n = len(runs)
        (line,) = ax.plot(grid, mean, label=f"{label} ({n} run{'s' if n != 1 else ''})")
        if n > 1:
            ax.fill_between(grid, low, high, color=line.get_color(), alpha=0.2, linewidth=0)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    return ax


def save_figure(fig, path: str | Path, *, dpi: int = 120) -> Path:
    """Save `fig` as PNG (or the suffix given), creating the folder; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    return path
