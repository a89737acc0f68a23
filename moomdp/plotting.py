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

from moomdp.results import Row, curves  # noqa: E402

REFERENCE = "bracis2016_goldmine_summary.csv"
PANELS = (("discounted_return", "disc_reward", "discounted return"), ("steps", "steps", "steps to finish"))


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


def plot_curves(rows: Iterable[Row], path: Path, reference: bool = False) -> None:
    """Write the two panels side by side to ``path`` (PNG)."""
    rows = list(rows)
    ref = reference_curves() if reference else {}
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    for ax, (metric, _, label) in zip(axes, PANELS):
        floor = 1.0 if metric == "steps" else float("-inf")  # steps are on a log axis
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
    axes[1].set_yscale("log")
    axes[0].set_title("Figure 2: discounted return of the greedy episode")
    axes[1].set_title("Figure 3: steps of the greedy episode")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
