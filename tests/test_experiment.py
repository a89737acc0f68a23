"""moomdp experiment: chunks, resumption, merged results and reports."""

import argparse
import json
from pathlib import Path

from conftest import moomdp

from moomdp.app.cli import _spin_flags
from moomdp.app.experiment import (
    PAIRED,
    chunk_sizes,
    chunks,
    default_spin_ms,
    longest_first,
    run_groups,
    startable,
)
from moomdp.app.launch import run_loopback
from moomdp.core.config import RunConfig
from moomdp.core.results import read_results

ARGS = [
    "--algorithms",
    "dooq,saql,dql,maql",
    "--trials",
    "3",
    "--chunk",
    "2",
    "--episodes",
    "20",
    "--eval-every",
    "10",
    "--time-limit",
    "0",
    "--loopback",
]


def test_chunks_cover_the_trials_once():
    parts = chunks(RunConfig(trials=5, first_trial=2), 2)
    assert [(p.first_trial, p.trials) for p in parts] == [(2, 2), (4, 2), (6, 1)]


def test_chunk_sizes_by_mode_and_by_algorithm():
    algorithms = ["dooq", "dql", "maql", "saql"]
    assert chunk_sizes(None, algorithms, 70, loopback=True) == dict.fromkeys(algorithms, 10)
    assert chunk_sizes(None, algorithms, 70, loopback=False) == dict.fromkeys(algorithms, 70)
    given = {"dooq": 7, "dql": 7, "maql": 3, "saql": 7}
    assert chunk_sizes("7,maql=3", algorithms, 70, loopback=False) == given
    assert chunk_sizes("dql=20", ["dql", "saql"], 70, loopback=True) == {"dql": 20, "saql": 10}


def test_the_longest_chunks_start_first_in_trial_order():
    todo = [
        (RunConfig(algorithm=alg, first_trial=first), Path(f"{alg}{first}"))
        for alg in ("saql", "maql", "dql", "dooq")
        for first in (10, 0)
    ]
    order = [str(where) for _, where in longest_first(todo)]
    assert order == ["dql0", "dql10", "dooq0", "dooq10", "maql0", "maql10", "saql0", "saql10"]


def test_a_distributed_experiment_runs_a_single_agent_run_beside_one_other():
    todo = [(RunConfig(algorithm=alg), Path(alg)) for alg in ("dql", "dooq", "maql", "saql")]
    dql, saql = todo[0][0], todo[3][0]
    assert startable(todo, [], PAIRED) == 0
    assert startable(todo, [dql], PAIRED) == 3  # SAQL's one agent beside DQL's three
    assert startable(todo[:3], [dql], PAIRED) is None  # never two runs of three agents
    assert startable(todo[:3], [saql], PAIRED) == 0
    assert startable(todo, [dql, saql], PAIRED) is None
    assert startable(todo, [dql], 2) == 0 and startable(todo, [dql, saql], 2) is None


def test_distributed_runs_side_by_side_sleep_between_messages_unless_told_otherwise():
    assert default_spin_ms(loopback=False, workers=PAIRED) == 0
    assert default_spin_ms(loopback=False, workers=2) == 0
    assert default_spin_ms(loopback=False, workers=1) is None  # alone: the components' default
    assert default_spin_ms(loopback=True, workers=2) is None
    assert _spin_flags(argparse.Namespace(spin_ms=None), 0.0) == ["--spin-ms", "0"]
    assert _spin_flags(argparse.Namespace(spin_ms=0.5), 0.0) == ["--spin-ms", "0.5"]  # given wins
    assert _spin_flags(argparse.Namespace(spin_ms=None)) == []


def test_dooq_dql_and_maql_share_their_runs_at_the_place_of_the_first():
    assert run_groups(["saql", "dql", "maql", "dooq"]) == [("saql",), ("dql", "maql", "dooq")]
    assert run_groups(["maql", "saql"]) == [("maql",), ("saql",)]
    shared = RunConfig(algorithm="maql,dql")
    todo = [(RunConfig(algorithm="dooq"), Path("d")), (shared, Path("s"))]
    assert [str(where) for _, where in longest_first(todo)] == ["s", "d"]  # as long as DQL's


def test_a_chunk_gives_the_rows_of_those_trials_in_a_whole_run():
    whole = run_loopback(RunConfig(trials=3, episodes=40, eval_every=20)).rows
    part = run_loopback(RunConfig(trials=2, first_trial=1, episodes=40, eval_every=20)).rows
    assert part == whole[2:]


def test_experiment_runs_resumes_and_reports(tmp_path):
    done = moomdp("experiment", *ARGS, "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    rows = read_results(tmp_path / "results.csv")
    assert sorted(p.name for p in tmp_path.glob("*/")) == ["dooq+dql+maql", "saql"]  # one run for three
    for alg in ("dooq", "saql", "dql", "maql"):
        alone = run_loopback(RunConfig(algorithm=alg, trials=3, episodes=20, eval_every=10)).rows
        assert [r for r in rows if r.algorithm == alg] == alone
    for name in ("figure2_discounted_return.png", "figure3_steps.png", "table2.md", "summary.md"):
        assert (tmp_path / name).stat().st_size > 100
    assert "| saql | 1.15e+10 | 15 | 1.73e+11 |" in (tmp_path / "table2.md").read_text()
    summary = (tmp_path / "summary.md").read_text()
    assert "| dooq | 20 |" in summary
    assert "## What was checked" in summary  # the original's map: its gaps are explained
    usage = tmp_path / "dooq+dql+maql" / "trials-0-1" / "usage.json"
    assert json.loads(usage.read_text())["peak_rss_mib"] > 10
    (tmp_path / "saql" / "trials-2-2" / "results.csv").unlink()  # as if interrupted there
    stale = tmp_path / "dooq" / "trials-0-2"  # DOO-Q's own chunk, from before it shared a run
    stale.mkdir(parents=True)
    (stale / "config.json").write_text(json.dumps(RunConfig(trials=3).to_dict()))
    (stale / "usage.json").write_text(json.dumps({"wall_seconds": 1e6, "peak_rss_mib": 1e6}))
    fused = [arg.replace("--loopback", "--fused") for arg in ARGS]  # the same chunks, the same rows
    again = moomdp("experiment", *fused, "--out", str(tmp_path), timeout=600)  # compiles each fused loop
    assert again.returncode == 0, again.stderr
    lines = (tmp_path / "summary.md").read_text().splitlines()
    cost = [line for line in lines if line.startswith("| dooq |")]
    assert float(cost[-1].split("|")[2]) < 100  # the stale chunk is neither merged nor counted
    assert again.stdout.count("done before") == 3 and "saql trials 2-2 done in" in again.stdout
    assert read_results(tmp_path / "results.csv") == rows


def test_an_experiment_on_another_domain_has_no_paper_columns(tmp_path):
    """The climbing game: the same chunks and merge, no Table II and no published curves
    (they are Goldmine's)."""
    args = ["--domain", "climbing", "--algorithms", "dooq,iql", "--trials", "2", "--episodes", "40",
            "--eval-every", "20", "--loopback", "--chunk", "1"]  # fmt: skip
    done = moomdp("experiment", *args, "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    rows = read_results(tmp_path / "results.csv")
    config = RunConfig(domain="climbing", algorithm="iql", trials=2, episodes=40, eval_every=20)
    alone = run_loopback(config).rows
    assert [r for r in rows if r.algorithm == "iql"] == alone
    assert not (tmp_path / "table2.md").exists()
    summary = (tmp_path / "summary.md").read_text()
    assert "| iql | 40 |" in summary and "What was checked" not in summary
    dooq = [line.split("|") for line in summary.splitlines() if line.startswith("| dooq | 40 |")]
    assert [cells[5] for cells in dooq] == [" - "] * 2  # no original to stand beside


def test_an_experiment_on_predator_prey_stands_beside_the_authors_results(tmp_path):
    args = ["--domain", "predator-prey", "--domain-arg", "preset=tcyb2018", "--algorithms", "dooq,random",
            "--trials", "2", "--episodes", "10", "--eval-every", "5", "--eval-episodes", "2",
            "--eval-starts", "2", "--eval-at-start", "true", "--loopback"]  # fmt: skip
    done = moomdp("experiment", *args, "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    assert {p.name for p in tmp_path.glob("*.png")} == {"figure3_steps.png", "qtable_entries.png"}
    summary = (tmp_path / "summary.md").read_text()
    assert summary.startswith("# Results on predator-prey beside TCYB 2019")
    steps = summary[summary.index("## steps") : summary.index("## qtable entries")]
    published = {line.split("|")[1].strip(): line.split("|")[5:7] for line in steps.splitlines()[4:] if line}
    assert published == {"dooq": [" 93.31 ± 1.35 ", " 250 "], "random": [" 100.96 ± 0.98 ", " 250 "]}
    assert "| steps | random | 10 |" in summary  # paired with DOO-Q on the same trials
