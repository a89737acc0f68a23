"""results.csv: one row per evaluation, and the statistics over trials."""

from __future__ import annotations

import csv
import math
import statistics
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import astuple, dataclass, fields
from pathlib import Path
from typing import Any

from moomdp.core.config import RunConfig
from moomdp.core.schedule import Episode

COLUMNS = ("algorithm", "trial", "episode", "steps", "return", "discounted_return", "qtable_entries")


@dataclass(frozen=True, order=True)
class Row:
    """One evaluation, the means over its episodes; ``episode`` counts the learning
    episodes done."""

    algorithm: str
    trial: int
    episode: int
    steps: float
    ret: float
    discounted_return: float
    qtable_entries: float


class Evaluations:
    """The rows of a run's evaluations, made from its episodes' results as they come:
    an evaluation's row is the means over its episodes, made at its last one."""

    def __init__(self, config: RunConfig) -> None:
        self.config = config
        self.rows: list[Row] = []
        self.open: dict[int, tuple[int, float, float]] = {}
        """Per trial (on the wire), the (steps, return, discounted return) summed over its
        evaluation in progress."""

    def add(self, trial: int, e: Episode, steps: int, ret: float, disc: float, entries: float) -> None:
        """The result of evaluation episode ``e`` of ``trial``; ``entries``: the Q-table
        size (the table does not change during an evaluation)."""
        total_steps, total_ret, total_disc = self.open.pop(trial, (0, 0.0, 0.0))
        total = (total_steps + steps, total_ret + ret, total_disc + disc)
        if not e.last:
            self.open[trial] = total
            return
        n = self.config.eval_episodes
        means = (total[0] / n, total[1] / n, total[2] / n)
        self.rows.append(Row(*self.config.trial_of(trial), e.label, *means, entries))


def run_summary(
    config: RunConfig,
    seconds: float,
    env_steps: int,
    episodes: int,
    trial_seconds: Mapping[int, float],
    trial_steps: Mapping[int, int],
) -> dict[str, Any]:
    """summary.json's counts and speeds of a run that took ``seconds``; per trial (on the
    wire) its wall time and steps. Not part of the deterministic results."""
    label = config.trial_label
    return {
        "env_steps": env_steps,
        "episodes": episodes,
        "run_seconds": round(seconds, 3),
        "env_steps_per_second": round(env_steps / seconds, 1) if seconds else None,
        "trial_seconds": {label(t): round(s, 3) for t, s in sorted(trial_seconds.items())},
        "trial_steps": {label(t): n for t, n in sorted(trial_steps.items())},
    }


def write_results(path: Path, rows: Iterable[Row]) -> None:
    """Write ``rows`` sorted, so the file never depends on arrival order."""
    with open(path, "w", newline="") as f:
        out = csv.writer(f, lineterminator="\n")
        out.writerow(COLUMNS)
        for row in sorted(rows):
            steps = int(row.steps) if row.steps == int(row.steps) else row.steps  # a whole count as one
            out.writerow((*astuple(row)[:3], steps, *astuple(row)[4:]))


def read_results(path: Path) -> list[Row]:
    """Parse a results.csv written by :func:`write_results`.

    Raises:
        ValueError: the file does not have the results columns.
    """
    with open(path, newline="") as f:
        reader = csv.reader(f)
        if tuple(next(reader, ())) != COLUMNS:
            raise ValueError(f"{path} is not a results.csv (expected columns {','.join(COLUMNS)})")
        types = [f.type for f in fields(Row)]
        conv = {"str": str, "int": int, "float": float}
        return [Row(*(conv[t](v) for t, v in zip(types, line))) for line in reader]


def t_quantile(df: int) -> float:
    """Two-sided 95% quantile of Student's t with ``df`` degrees of freedom."""
    exact = {1: 12.7062, 2: 4.3027, 3: 3.1824, 4: 2.7764}
    if df in exact:
        return exact[df]
    # Cornish-Fisher expansion around the normal quantile: error < 1e-3 for df >= 5.
    z = 1.959964
    return (
        z
        + (z**3 + z) / (4 * df)
        + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * df**2)
        + (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / (384 * df**3)
    )


def mean_ci(values: Sequence[float]) -> tuple[float, float]:
    """Mean and half-width of its 95% confidence interval (0 for a single value)."""
    mean = statistics.fmean(values)
    if len(values) < 2:
        return mean, 0.0
    return mean, t_quantile(len(values) - 1) * statistics.stdev(values) / math.sqrt(len(values))


def curves(rows: Iterable[Row], metric: str) -> dict[str, list[tuple[int, float, float, int]]]:
    """Per algorithm: (episode, mean, CI half-width, trials) of ``metric`` per episode."""
    groups: dict[str, dict[int, list[float]]] = defaultdict(lambda: defaultdict(list))
    for row in rows:
        groups[row.algorithm][row.episode].append(getattr(row, metric))
    return {
        alg: [(ep, *mean_ci(vals), len(vals)) for ep, vals in sorted(by_ep.items())]
        for alg, by_ep in groups.items()
    }
