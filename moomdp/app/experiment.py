"""``moomdp experiment``: the paper's comparison, every algorithm on the same states.

The trials of each algorithm run in chunks, each chunk a ``moomdp run`` of its own
(loopback, fused or distributed) in ``DIR/<algorithm>/trials-<a>-<b>/``; DOO-Q's, DQL's and
MAQL's, whose nodes are alike, share their chunks (:func:`run_groups`, in
``DIR/dooq+dql+maql/``), so one tick serves all three. Up to ``workers`` chunks run at
once so the trials spread over the cores (distributed, by default one at a time with a
single-agent run beside it: :data:`PAIRED`), the longest first (:data:`LONGEST_FIRST`)
so that the last ones to finish are short. A chunk whose results.csv is there with the
same configuration is not run again, so an interrupted experiment resumes where it
stopped. Trial i has the same base state and generators in every chunking, so the
merged results do not depend on the chunk size or the number of workers.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path

from moomdp.app.plotting import plot_metric, reference_curves
from moomdp.core.algorithms import SHARE_NODES
from moomdp.core.config import ConfigError, RunConfig
from moomdp.core.results import Row, curves, mean_ci, read_results, write_results
from moomdp.domains.goldmine.table2 import table2
from moomdp.runtime.component import RunError

LONGEST_FIRST = ("dql", "dooq", "iql", "maql", "saql", "random")
"""The algorithms by the wall time of a chunk of Goldmine's paper run, longest first
(DQL's trials take the most steps, SAQL's are cheap single moves)."""

LOOPBACK_CHUNK, LOOPBACK_WORKERS = 10, 2
"""Trials per loopback run, and runs at once: small chunks, two at a time, keep both
cores busy."""
PAIRED = 0
"""``workers`` of a distributed experiment by default: one run at a time, and a run of a
single agent node (SAQL's) beside it. A lockstep tick costs about the same whatever its
batch, so a distributed run takes every trial of its algorithm, which costs one run's
ticks instead of one per chunk. Two runs of three agents at once gain nothing on two
cores, but a SAQL run, three processes and one of them an agent, fits beside one
(docs/performance.md has the figures)."""
SIDE_BY_SIDE_SPIN_MS = 0.0
"""``--spin-ms`` of a distributed experiment's runs when more than one can run at once
(:data:`PAIRED` included), unless given: a process that polls for its next message
holds a core the run beside it could use (docs/performance.md has the figures)."""

CHECKED = (
    "## What was checked\n\n"
    "The SAQL and MAQL gaps are the original code's artefacts: the project's\n"
    "docs/experiment/original.md runs each as a switch and measures what it accounts for;\n"
    "docs/experiment/checked.md has the causes ruled out before.\n"
)


def default_spin_ms(loopback: bool, workers: int) -> float | None:
    """``--spin-ms`` of the runs when none is given: :data:`SIDE_BY_SIDE_SPIN_MS` for
    distributed runs that may go side by side, else None (the components' own)."""
    return SIDE_BY_SIDE_SPIN_MS if not loopback and workers != 1 else None


def run_groups(algorithms: Sequence[str]) -> list[tuple[str, ...]]:
    """``algorithms`` in the runs they share: those of :data:`SHARE_NODES` together, at
    the place of the first of them."""
    shared = tuple(a for a in algorithms if a in SHARE_NODES)
    if len(shared) < 2:
        return [(a,) for a in algorithms]
    return [shared if a == shared[0] else (a,) for a in algorithms if a not in shared[1:]]


def chunk_sizes(spec: str | None, algorithms: Sequence[str], trials: int, loopback: bool) -> dict[str, int]:
    """Trials per run of each algorithm, from ``--chunk``: comma-separated ``N`` (every
    algorithm) and ``ALGORITHM=N`` (that one); the mode's defaults fill in the rest.

    Raises:
        ConfigError: a size that is not a positive integer, or an unknown algorithm.
    """
    sizes = dict.fromkeys(algorithms, LOOPBACK_CHUNK if loopback else trials)
    for item in spec.split(",") if spec else []:
        name, _, size = item.rpartition("=")
        if name and name not in algorithms:
            raise ConfigError(f"--chunk names {name}, which is not one of {', '.join(algorithms)}")
        if not size.isdigit() or int(size) < 1:
            raise ConfigError(f"--chunk takes N or ALGORITHM=N with N at least 1, not {item!r}")
        sizes.update({name: int(size)} if name else dict.fromkeys(algorithms, int(size)))
    return sizes


def chunks(config: RunConfig, size: int) -> list[RunConfig]:
    """``config``'s trials split into runs of at most ``size`` trials."""
    return [
        dataclasses.replace(
            config, first_trial=first, trials=min(size, config.first_trial + config.trials - first)
        )
        for first in range(config.first_trial, config.first_trial + config.trials, size)
    ]


def longest_first(todo: Sequence[tuple[RunConfig, Path]]) -> list[tuple[RunConfig, Path]]:
    """``todo`` in the order to start it: by :data:`LONGEST_FIRST`, then trials."""
    return sorted(
        todo,
        key=lambda item: (min(map(LONGEST_FIRST.index, item[0].algorithms)), item[0].first_trial),
    )


def startable(
    todo: Sequence[tuple[RunConfig, Path]], running: Sequence[RunConfig], workers: int
) -> int | None:
    """Index in ``todo`` of the run to start now beside ``running``, if any (``workers``
    runs at once, or with :data:`PAIRED` one run and a single-agent run beside it)."""
    if workers != PAIRED:
        return 0 if todo and len(running) < workers else None
    if not running:
        return 0 if todo else None
    if len(running) == 1:
        beside_one = len(running[0].roles) == 1
        return next((i for i, (part, _) in enumerate(todo) if beside_one or len(part.roles) == 1), None)
    return None


def _group_dir(out: Path, group: tuple[str, ...]) -> Path:
    return out / "+".join(group)


def _name(part: RunConfig) -> str:
    return f"{part.algorithm} trials {part.first_trial}-{part.first_trial + part.trials - 1}"


def _done(out: Path, config: RunConfig) -> bool:
    try:
        return (
            json.loads((out / "config.json").read_text()) == config.to_dict()
            and (out / "results.csv").exists()
        )
    except (OSError, ValueError):
        return False


def run_experiment(
    base: RunConfig,
    algorithms: Sequence[str],
    out: Path,
    chunk: dict[str, int],
    workers: int,
    flags: Sequence[str],
) -> list[Row]:
    """Run (or resume) every algorithm; write the merged results and the reports.
    ``flags`` go to every chunk's ``moomdp run`` (its mode among them)."""
    from moomdp.app.flags import config_flags
    from moomdp.app.launch import cli_process

    todo = []
    groups = run_groups(algorithms)
    for group in groups:
        config = dataclasses.replace(base, algorithm=",".join(group), run_id=f"exp-{'-'.join(group)}")
        for part in chunks(config, min(chunk[a] for a in group)):
            where = _group_dir(out, group) / f"trials-{part.first_trial}-{part.first_trial + part.trials - 1}"
            if _done(where, part):
                print(f"{_name(part)}: done before")
            else:
                todo.append((part, where))
    todo = longest_first(todo)
    running: list[tuple[subprocess.Popen, RunConfig, Path, float]] = []
    finished = 0
    try:
        while todo or running:
            while (next_run := startable(todo, [item[1] for item in running], workers)) is not None:
                part, where = todo.pop(next_run)
                where.mkdir(parents=True, exist_ok=True)
                args = ["run", *config_flags(part), *flags, "--out", str(where)]
                log = open(where / "log.txt", "w")
                running.append((cli_process(args, stdout=log, stderr=log), part, where, time.monotonic()))
            time.sleep(0.2)
            for item in list(running):
                proc, part, where, started = item
                # wait4, not poll: it also gives the chunk's peak RSS (the whole run, in loopback)
                pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
                if pid == 0:
                    continue
                proc.returncode = os.waitstatus_to_exitcode(status)
                running.remove(item)
                usage_file = {
                    "wall_seconds": time.monotonic() - started,
                    "peak_rss_mib": usage.ru_maxrss / 1024,
                }
                (where / "usage.json").write_text(json.dumps(usage_file) + "\n")
                if proc.returncode != 0:
                    raise RunError(f"{_name(part)} failed; see {where}/log.txt")
                finished += 1
                total = finished + len(todo) + len(running)
                took = time.monotonic() - started
                print(f"{_name(part)} done in {took:.0f} s ({finished} of {total})", flush=True)
    finally:
        for proc, *_ in running:
            proc.terminate()
    rows = [
        row
        for group in groups
        for part in sorted(_group_dir(out, group).glob("trials-*"))
        for row in read_results(part / "results.csv")
    ]
    write_results(out / "results.csv", rows)
    print(f"wrote {', '.join(write_reports(rows, base, algorithms, out))} in {out}/")
    return rows


FIGURES = {
    "discounted_return": "figure2_discounted_return.png",
    "steps": "figure3_steps.png",
    "qtable_entries": "qtable_entries.png",
}
"""The figure of each metric (Goldmine's paper numbers the first two)."""


def write_reports(rows: list[Row], base: RunConfig, algorithms: Sequence[str], out: Path) -> list[str]:
    """The figures, table2.md (Goldmine's) and summary.md of a finished experiment,
    beside the domain's published results if it has them; returns the files' names."""
    domain = base.domain_model
    reference = domain.reference
    ref = reference_curves(reference)
    metrics = [m for m in FIGURES if m in ref] or ["discounted_return", "steps"]
    written = []
    for metric in metrics:
        plot_metric(rows, metric, out / FIGURES[metric], reference=reference)
        written.append(FIGURES[metric])
    goldmine = base.domain == "goldmine"
    if goldmine:  # Table II counts Goldmine's states
        spec = domain.spec
        sizes = table2(spec.cells, spec.miners, spec.gold, spec.n_actions)
        stored = {alg: points[-1][1] for alg, points in curves(rows, "qtable_entries").items()}
        lines = [
            f"# Table II: {spec.width}x{spec.height} grid, {spec.miners} miners, {spec.gold} gold, "
            f"{spec.n_actions} actions",
            "",
            "| algorithm | abs(S) | abs(A) | abs(S) x abs(A) | entries stored at the end (mean) |",
            "|---|---|---|---|---|",
        ]
        for alg in (a for a in algorithms if a in sizes):  # the random baseline keeps no table
            s, a = sizes[alg]
            lines.append(f"| {alg} | {s:.2e} | {a} | {s * a:.2e} | {stored.get(alg, float('nan')):,.0f} |")
        (out / "table2.md").write_text("\n".join(lines) + "\n")
        written.append("table2.md")

    lines = (
        [
            f"# Results on {base.domain} beside {reference.label} (mean ± 95% CI over trials)",
            "",
            "(outside): this project's mean lies outside the original's 95% confidence interval, but the",
            "two intervals overlap: a gap within what this run's trials can tell apart from chance.",
            "(disjoint): the two intervals do not overlap: a real difference"
            + ("; *What was checked* below says what could cause it." if goldmine else "."),
            "",
        ]
        if reference
        else [f"# Results on {base.domain} (mean ± 95% CI over trials)", ""]
    )
    checkpoints = reference.checkpoints if reference else ()
    for metric in metrics:
        lines += _metric_table(rows, ref.get(metric, {}), metric, algorithms, checkpoints)
    lines += _paired_differences(rows, metrics, algorithms, checkpoints)
    lines += _cost(out, algorithms)
    if goldmine and (spec.width, spec.height, spec.miners, spec.gold) == (5, 5, 3, 6):  # the original's map
        lines += ["", CHECKED]
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    return ["results.csv", *written, "summary.md"]


def _episodes(points: dict, checkpoints: Sequence[int]) -> list[int]:
    """The checkpoints a curve reaches, and its last episode."""
    last = max(points, default=None)
    return sorted({e for e in (*checkpoints, last) if e is not None and e <= (last or 0)})


def _metric_table(
    rows: list[Row], theirs: dict, metric: str, algorithms: Sequence[str], checkpoints: Sequence[int]
) -> list[str]:
    ours = curves(rows, metric)
    lines = [
        f"## {metric.replace('_', ' ')}",
        "",
        "| algorithm | episode | this project | trials | original | trials |",
        "|---|---|---|---|---|---|",
    ]
    for alg in algorithms:
        mine = {ep: (m, c, n) for ep, m, c, n in ours.get(alg, [])}
        orig = {ep: (m, c, n) for ep, m, c, n in theirs.get(alg, [])}
        for ep in _episodes(mine, checkpoints):
            a, b = mine.get(ep), orig.get(ep)
            gap = abs(a[0] - b[0]) if a and b else 0.0
            flag = " (disjoint)" if b and gap > a[1] + b[1] else " (outside)" if b and gap > b[1] else ""
            mine_cell = f"{a[0]:.2f} ± {a[1]:.2f}{flag} | {a[2]}" if a else "- | -"
            orig_cell = f"{b[0]:.2f} ± {b[1]:.2f} | {b[2]}" if b else "- | -"
            lines.append(f"| {alg} | {ep} | {mine_cell} | {orig_cell} |")
    return [*lines, ""]


def _paired_differences(
    rows: list[Row], metrics: Sequence[str], algorithms: Sequence[str], checkpoints: Sequence[int]
) -> list[str]:
    """Each algorithm minus the first, trial by trial (they share their trials' starts)."""
    if len(algorithms) < 2:
        return []
    first = algorithms[0]
    by = {(r.algorithm, r.trial, r.episode): r for r in rows}
    lines = [
        f"## paired differences: each algorithm minus {first}, on the same trials",
        "",
        "| metric | algorithm | episode | difference | trials |",
        "|---|---|---|---|---|",
    ]
    for metric in metrics:
        for alg in algorithms[1:]:
            episodes = {ep for (a, _, ep) in by if a == alg}
            for ep in _episodes(dict.fromkeys(episodes), checkpoints):
                pairs = [
                    getattr(by[alg, t, ep], metric) - getattr(r, metric)
                    for (a, t, e), r in by.items()
                    if a == first and e == ep and (alg, t, ep) in by
                ]
                if pairs:
                    mean, ci = mean_ci(pairs)
                    row = f"{metric.replace('_', ' ')} | {alg} | {ep} | {mean:+.2f} ± {ci:.2f} | {len(pairs)}"
                    lines.append(f"| {row} |")
    return [*lines, ""]


def _cost(out: Path, algorithms: Sequence[str]) -> list[str]:
    spent = {alg: [0.0, 0, 0.0] for alg in algorithms}  # seconds, trials, peak RSS
    for group in run_groups(algorithms):  # only the chunks whose rows were merged
        for part in _group_dir(out, group).glob("trials-*/"):
            if not (part / "usage.json").exists():
                continue
            trials = json.loads((part / "config.json").read_text())["trials"]
            used = json.loads((part / "usage.json").read_text())
            for alg in group:
                total = spent[alg]
                total[0] += used["wall_seconds"] / len(group)  # a shared chunk's time, split
                total[1] += trials
                total[2] = max(total[2], used["peak_rss_mib"])
    usage = {
        alg: (f"{seconds / trials:.1f}", f"{peak:.0f}") if trials else ("-", "-")
        for alg, (seconds, trials, peak) in spent.items()
    }
    lines = [
        "## cost",
        "",
        "Wall time of the chunks divided by their trials (chunks of several trials run their trials",
        "together, several chunks run at once, and a chunk of two algorithms splits its time between",
        "them), and the largest peak RSS of a chunk's process.",
        "",
        "| algorithm | seconds per trial | peak RSS (MiB) |",
        "|---|---|---|",
    ]
    return lines + [f"| {alg} | {usage[alg][0]} | {usage[alg][1]} |" for alg in algorithms]
