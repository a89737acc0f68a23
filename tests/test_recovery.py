"""Kill a component in the middle of a distributed run, bring it back: the results are
those of a run without the fault. Plus the checkpoint files' own guarantees."""

import os
import signal
import time

import pytest
from conftest import loopback_results, run_killing_an_agent, spawn, wait_into_run

from moomdp.runtime.checkpoint import CheckpointError, read_manifests, read_part, write_manifest, write_part

# capped episodes: what is tested is the recovery, which needs episodes, not long ones
RUN = ["--trials", "2", "--episodes", "150", "--eval-every", "50", "--seed", "4", "--learn-cap", "100",
       "--eval-cap", "100", "--checkpoint-every", "10"]  # fmt: skip


@pytest.fixture(scope="module")
def clean_csv(tmp_path_factory):
    return loopback_results(tmp_path_factory, RUN)


def start(router, tmp_path, run_id, run=RUN):
    common = ["--run-id", run_id, "--connect", router, "--timeout", "30"]
    state = ["--state-dir", str(tmp_path / "state")]
    cmds = {
        "orchestrator": ["-v", "orchestrator", *common, *run, "--out", str(tmp_path / "out")],
        "env-server": ["env-server", *common, *state],
        **{f"miner-{i}": ["agent", "--agent", f"miner-{i}", *common, *state] for i in range(3)},
    }
    return cmds, {name: spawn(*cmd) for name, cmd in cmds.items()}


@pytest.mark.parametrize(
    "victim",
    [
        # an agent killed and resumed is also tested through `moomdp run`'s supervisor and
        # with access control; the orchestrator, while it writes checkpoints: these two
        # variants run with -m slow
        pytest.param("miner-1", marks=pytest.mark.slow),
        "env-server",
        pytest.param("orchestrator", marks=pytest.mark.slow),
    ],
)
def test_sigkill_and_restart_gives_the_results_of_a_clean_run(router, tmp_path, clean_csv, victim):
    cmds, procs = start(router, tmp_path, f"kill-{victim}")
    wait_into_run(procs["orchestrator"], 3)
    assert procs[victim].poll() is None, "the run ended before the kill"
    os.kill(procs[victim].pid, signal.SIGKILL)
    procs[victim].wait()
    time.sleep(0.5)
    if victim == "orchestrator":
        again = [
            "orchestrator",
            "--run-id",
            "kill-orchestrator",
            "--connect",
            router,
            "--resume",
            str(tmp_path / "out"),
        ]
    else:
        again = [*cmds[victim], "--resume"]
    procs[victim] = spawn(*again)
    for name, proc in procs.items():
        _, err = proc.communicate(timeout=180)
        assert proc.returncode == 0, (name, err)
    assert (tmp_path / "out" / "results.csv").read_text() == clean_csv


def wait_for_file(path, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists():
        assert time.monotonic() < deadline, f"{path} was not written in {timeout} s"
        time.sleep(0.1)


def test_killing_the_orchestrator_while_checkpoints_are_written(router, tmp_path, clean_csv):
    # a checkpoint after every episode: the kills land in the middle of writing one
    # (parts written, manifest not yet) about as often as between two
    every_episode = [*RUN[:-1], "1"]
    cmds, procs = start(router, tmp_path, "kill-mid-write", every_episode)
    resume = [
        "orchestrator",
        "--run-id",
        "kill-mid-write",
        "--connect",
        router,
        "--resume",
        str(tmp_path / "out"),
    ]
    for delay in (4.0, 2.5):
        wait_for_file(tmp_path / "out" / "config.json")  # on a loaded machine, starting takes a while
        time.sleep(delay)
        os.kill(procs["orchestrator"].pid, signal.SIGKILL)
        procs["orchestrator"].wait()
        procs["orchestrator"] = spawn(*resume)
    for name, proc in procs.items():
        _, err = proc.communicate(timeout=240)
        assert proc.returncode == 0, (name, err)
    assert (tmp_path / "out" / "results.csv").read_text() == clean_csv


def test_run_supervises_and_restarts_a_killed_agent(tmp_path, clean_csv):
    run_killing_an_agent([*RUN, "--out", str(tmp_path)], "supervised", "miner-2")
    assert (tmp_path / "results.csv").read_text() == clean_csv


def test_damaged_checkpoints_are_detected_and_the_previous_one_is_used(tmp_path):
    sha = write_part(tmp_path / "part.pkl", {"q": [1.0, 2.0]})
    assert read_part(tmp_path / "part.pkl", sha) == {"q": [1.0, 2.0]}
    (tmp_path / "part.pkl").write_bytes((tmp_path / "part.pkl").read_bytes()[:-3])  # truncated
    with pytest.raises(CheckpointError, match="damaged"):
        read_part(tmp_path / "part.pkl", sha)
    with pytest.raises(CheckpointError, match="missing"):
        read_part(tmp_path / "nope.pkl", sha)
    write_manifest(tmp_path, 1, {"parts": {"a": "x"}})
    write_manifest(tmp_path, 2, {"parts": {"a": "y"}})
    newest = tmp_path / "checkpoint-000002.json"
    newest.write_text(newest.read_text().replace('"y"', '"z"'))  # bit rot
    (tmp_path / "checkpoint-000003.json").write_text('{"checkpoint": 3, "sha')  # a crash mid-write
    intact, skipped = read_manifests(tmp_path)
    assert intact == [(1, {"parts": {"a": "x"}})]
    assert [s.split(" (")[0] for s in skipped] == [
        "skipped damaged checkpoint checkpoint-000002.json",
        "skipped damaged checkpoint checkpoint-000003.json",
    ]
    assert not list(tmp_path.glob(".*.tmp"))  # atomic writes leave no temporary behind
