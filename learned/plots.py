"""Training curves: one run's (metrics.png) and several runs' side by side (the analogue of the paper's Fig. 4.1)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import atomic


def save_figure(figure, path: str | Path, dpi: int = 110) -> Path:
    """Write a pyplot figure as a PNG, whole or not at all (:mod:`learned.atomic`), and close it."""
    from matplotlib import pyplot as plt

    with atomic.replacing(path) as scratch:
        figure.savefig(scratch, dpi=dpi)
    plt.close(figure)
    return Path(path)


def _fit_shares(axis, values: list[float]) -> None:
    """Scale a panel of shares (accuracy, success) from the multiple of 0.1 just below its lowest value, to 1.

    Not from 0: curves of a run between 95 and 99 % were flat lines at the
    top of a 0-1 panel, and where they levelled off could not be seen.
    """
    finite = [v for v in values if v is not None and np.isfinite(v)]
    low = np.floor(10 * (min(finite, default=0.0) - 0.02)) / 10
    axis.set_ylim(max(0.0, low), 1.01)


def _integer_epochs(axis) -> None:
    from matplotlib.ticker import MaxNLocator

    axis.xaxis.set_major_locator(MaxNLocator(integer=True))


def plot_history(history: list[dict], path: str | Path, best_epoch: int | None = None, watched: str = "accuracy") -> None:
    """Loss, accuracy, success rate and epoch time per epoch, for every scored split, as one PNG.

    ``best_epoch``, when given, is marked in every panel: the validation
    epoch whose weights the run keeps (early stopping's choice, by its
    validation ``watched`` score).
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    epochs = [row["epoch"] for row in history]
    splits = [split for split in ("train", "validation", "test") if history[0].get(f"{split}_accuracy") is not None]
    figure, axes = plt.subplots(2, 2, figsize=(9, 6.5), constrained_layout=True)
    panels = [
        (axes[0, 0], "loss", [("loss", "train loss")]),
        (axes[0, 1], "accuracy (ties count)", [(f"{split}_accuracy", split) for split in splits]),
        (axes[1, 0], "success rate", [(f"{split}_success", split) for split in splits]),
        (axes[1, 1], "epoch time (s)", [("epoch_seconds", "training pass")]),
    ]
    for axis, title, series in panels:
        for key, label in series:
            axis.plot(epochs, [row[key] for row in history], marker="o", markersize=3, label=label)
        if best_epoch is not None:
            axis.axvline(best_epoch, color="gray", linestyle="--", linewidth=1, label=f"weights kept (epoch {best_epoch})")
        axis.set_title(title)
        axis.set_xlabel("epoch")
        _integer_epochs(axis)
        axis.grid(alpha=0.3)
        axis.legend(fontsize=8)
    for axis, _, series in panels[1:3]:  # accuracy and success
        _fit_shares(axis, [row[key] for row in history for key, _ in series])
    last = history[-1]["epoch"]
    kept = "" if best_epoch is None else f"; weights of epoch {best_epoch}" + (", the start" if best_epoch == 0 else "")
    figure.suptitle(f"{last} epochs{kept}" + (f" (best validation {watched})" if kept else ""))
    save_figure(figure, path)


def plot_histories(histories: dict[str, list[dict]], path: str | Path, title: str = "") -> None:
    """Several runs' training loss, training accuracy and test accuracy per epoch in one PNG (Fig. 4.1's layout)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    last = max(row["epoch"] for history in histories.values() for row in history)
    figure, axes = plt.subplots(1, 3, figsize=(13, 4), constrained_layout=True)
    panels = [
        ("loss", "training loss"),
        ("train_accuracy", "training accuracy (ties count)"),
        ("test_accuracy", "test accuracy (ties count)"),
    ]
    for axis, (key, name) in zip(axes, panels):
        for label, history in histories.items():
            axis.plot([row["epoch"] for row in history], [row[key] for row in history], marker="o", markersize=3, label=label)
        axis.set_title(name)
        axis.set_xlabel("epoch")
        axis.set_xticks(range(1, last + 1, max(1, last // 10)))
        axis.grid(alpha=0.3)
    for axis, (key, _) in zip(axes[1:], panels[1:]):
        _fit_shares(axis, [row[key] for history in histories.values() for row in history])
    # below the panels: inside one, the legend hid the curves of the runs that start lowest
    figure.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncol=len(histories), fontsize=8)
    if title:
        figure.suptitle(title)
    save_figure(figure, path)
