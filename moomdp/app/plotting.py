"""Learning curves: a metric per evaluation (discounted return and steps are the
paper's Figures 2 and 3), mean over trials with a shaded 95% confidence interval;
optionally the domain's published results (``Domain.reference``), dashed."""

from __future__ import annotations

import csv
from collections.abc import Iterable
from importlib import resources
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from moomdp.core.domain import Reference  # noqa: E402
from moomdp.core.results import Row, curves  # noqa: E402

PANELS = (("discounted_return", "disc_reward", "discounted return"), ("steps", "steps", "steps"))
"""The run's metrics a figure shows: results.csv's column, the reference's, the label."""
METRICS = (*PANELS, ("qtable_entries", "qtable", "Q-table entries per agent"))


def reference_curves(
    reference: Reference | None,
) -> dict[str, dict[str, list[tuple[int, float, float, int]]]]:
    """Published results (see ``Domain.reference``), per metric it has and algorithm:
    (episode, mean, CI half-width, trials); none without a reference."""
    out: dict[str, dict[str, list]] = {}
    if reference is None:
        return out
    text = resources.files(reference.package).joinpath(reference.resource).read_text()
    renamed = dict(reference.renamed)
    for rec in csv.DictReader(text.splitlines()):
        algorithm = rec["algorithm"].lower()
        for metric, column, _ in METRICS:
            if f"{column}_mean" in rec:
                out.setdefault(metric, {}).setdefault(renamed.get(algorithm, algorithm), []).append(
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


def _panel(ax, rows: list[Row], metric: str, ref: dict, label: str) -> None:
    """One metric: this run's curves, and the reference's (``label``) for the same algorithms."""
    text = next(text for name, _, text in METRICS if name == metric)
    floor = 1.0 if metric == "steps" else float("-inf")  # steps go on a log axis
    colors = {
        alg: _curve(ax, points, f"{alg} (this run)", None, False, floor)
        for alg, points in sorted(curves(rows, metric).items())
    }
    for alg, points in sorted(ref.get(metric, {}).items()):
        if not colors or alg in colors:
            _curve(ax, points, f"{alg} ({label})", colors.get(alg), True, floor)
    ax.set_xlabel("learning episodes")
    ax.set_ylabel(text)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    if metric == "steps":
        ax.set_yscale("log")
    ax.set_title(f"{text} per evaluation (mean, 95% CI over trials)")


def plot_curves(rows: Iterable[Row], path: Path, reference: Reference | None = None) -> None:
    """Discounted return and steps side by side in one PNG at ``path``."""
    rows, ref = list(rows), reference_curves(reference)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    for ax, (metric, _, _) in zip(axes, PANELS):
        _panel(ax, rows, metric, ref, reference.label if reference else "")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_metric(rows: Iterable[Row], metric: str, path: Path, reference: Reference | None = None) -> None:
    """One metric's figure at ``path``."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    _panel(ax, list(rows), metric, reference_curves(reference), reference.label if reference else "")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
