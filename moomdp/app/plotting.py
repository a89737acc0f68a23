"""Figures 2 and 3 of the paper: discounted return and steps per evaluation episode,
mean over trials with a shaded 95% confidence interval; optionally the original."""

from __future__ import annotations

import csv
from collections.abc import Iterable
from importlib import resources
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from moomdp.core.results import Row, curves  # noqa: E402

REFERENCE = "bracis2016_goldmine_summary.csv"
PANELS = (("discounted_return", "disc_reward", "discounted return"), ("steps", "steps", "steps"))


def reference_curves() -> dict[str, dict[str, list[tuple[int, float, float, int]]]]:
    """The original results (MIT licensed, see moomdp/data/NOTICE.md), per metric and
    algorithm: (episode, mean, CI half-width, trials)."""
    text = resources.files("moomdp.data").joinpath(REFERENCE).read_text()
    out: dict[str, dict[str, list]] = {metric: {} for metric, _, _ in PANELS}
    for rec in csv.DictReader(text.splitlines()):
        for metric, column, _ in PANELS:
            out[metric].setdefault(rec["algorithm"].lower(), []).append(
                (
                    int(rec["episode"]),
                    float(rec[f"{column}_mean"]),
                    float(rec[f"{column}_ci95"]),
                    int(rec["trials"]),
                )
            )
    return out


def _curve(ax, points, label: str, color, dashed: bool, floor: float):
    """One mean curve with its shaded 95% CI (clipped at ``floor`` for log axes)."""
    ep, mean, ci, _ = zip(*points)
    (line,) = ax.plot(ep, mean, linestyle="--" if dashed else "-", color=color, label=label)
    low = [max(m - c, floor) for m, c in zip(mean, ci)]
    high = [m + c for m, c in zip(mean, ci)]
    ax.fill_between(ep, low, high, color=line.get_color(), alpha=0.1 if dashed else 0.25)
    return line.get_color()


def _panel(ax, rows: list[Row], metric: str, ref: dict) -> None:
    """One metric: this run's curves, and the original's for the same algorithms."""
    label = next(text for name, _, text in PANELS if name == metric)
    floor = 1.0 if metric == "steps" else float("-inf")  # steps go on a log axis
    colors = {
        alg: _curve(ax, points, f"{alg} (this run)", None, False, floor)
        for alg, points in sorted(curves(rows, metric).items())
    }
    for alg, points in sorted(ref.get(metric, {}).items()):
        if not colors or alg in colors:
            _curve(ax, points, f"{alg} (BRACIS 2016)", colors.get(alg), True, floor)
    ax.set_xlabel("learning episodes")
    ax.set_ylabel(label)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    if metric == "steps":
        ax.set_yscale("log")
    figure = "Figure 2" if metric == "discounted_return" else "Figure 3"
    ax.set_title(f"{figure}: {label} of the greedy episode")


def plot_curves(rows: Iterable[Row], path: Path, reference: bool = False) -> None:
    """Figures 2 and 3 side by side in one PNG at ``path``."""
    rows, ref = list(rows), reference_curves() if reference else {}
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    for ax, (metric, _, _) in zip(axes, PANELS):
        _panel(ax, rows, metric, ref)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_metric(rows: Iterable[Row], metric: str, path: Path, reference: bool = False) -> None:
    """One figure (``discounted_return``: Figure 2, ``steps``: Figure 3) at ``path``."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    _panel(ax, list(rows), metric, reference_curves() if reference else {})
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
