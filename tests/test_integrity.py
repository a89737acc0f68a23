"""Well-formed messages that the run's own components would never send, from a client
on an open router: none of them may change the results, stop the run or destroy its
checkpoints, and each is counted where it was refused."""

import json
import time

import pytest
from conftest import loopback_results, spawn, wait_into_run

from moomdp.app.watch import _result_row
from moomdp.core.protocol import Keys, encode
from moomdp.runtime.zenoh_bus import ZenohBus, zenoh_config

RUN = ["--trials", "2", "--episodes", "120", "--eval-every", "40", "--seed", "5", "--learn-cap", "100",
       "--eval-cap", "100", "--checkpoint-every", "20"]  # fmt: skip


@pytest.fixture(scope="module")
def clean_csv(tmp_path_factory):
    return loopback_results(tmp_path_factory, RUN)


def attack(endpoint: str, run_id: str) -> None:
    """A forged checkpoint command far ahead, a stop, reports and an orchestrator token."""
    keys = Keys(run_id)
    bus = ZenohBus(zenoh_config("client", [endpoint]))
    try:
        bus.publish(keys.control, encode("control", run_id, cmd="checkpoint", checkpoint=999999))
        bus.publish(keys.control, encode("control", run_id, cmd="stop"))
        for ident in ("env-server", "miner-0"):
            bus.publish(keys.report(ident), encode("report", run_id, id=ident, rejected={}, dropped=0))
        token = bus.declare_token(keys.alive("orchestrator", "fake"))
        time.sleep(1.0)
        token.undeclare()
        time.sleep(0.5)
    finally:
        bus.close()


def test_forged_control_reports_and_tokens_change_nothing(router, tmp_path, clean_csv):
    common = ["--run-id", "forged", "--connect", router]
    state = ["--state-dir", str(tmp_path / "state")]
    procs = {
        "orchestrator": spawn("-v", "orchestrator", *common, *RUN, "--out", str(tmp_path / "out")),
        "env-server": spawn("env-server", *common, *state),
        **{f"miner-{i}": spawn("agent", "--agent", f"miner-{i}", *common, *state) for i in range(3)},
    }
    wait_into_run(procs["orchestrator"], 1)
    attack(router, "forged")
    for name, proc in procs.items():
        _, err = proc.communicate(timeout=180)
        assert proc.returncode == 0, (name, err)
    assert (tmp_path / "out" / "results.csv").read_text() == clean_csv
    rejected = json.loads((tmp_path / "out" / "summary.json").read_text())["rejected_messages"]
    for ident in ("env-server", "miner-0", "miner-1", "miner-2"):
        assert rejected[ident]["moomdp/forged/control a stop while trials are still due"] == 1, rejected
        assert rejected[ident]["moomdp/forged/control a checkpoint that does not follow the last one"] == 1
        assert rejected[ident] == rejected["miner-1"]  # the forged reports did not replace theirs
    for ident in ("env-server", "miner-0"):
        assert (
            rejected["orchestrator"][
                f"moomdp/forged/report/{ident} a report before the stop, or a second one"
            ]
            == 1
        )
    parts = sorted(p.name for p in (tmp_path / "state" / "forged" / "miner-0").glob("part-*.pkl"))
    assert parts and "part-999999.pkl" not in parts


def test_watch_ignores_malformed_result_rows():
    assert _result_row((0, 11, 30, 500.0, 120.5, 10.0), 0)
    assert not _result_row((0, 11, 30, "600", 120.5, 10.0), 0)  # the row that crashed a frame
    assert not _result_row((0, 11, 30), 0)
    assert not _result_row((1, 11, 30, 500.0, 120.5, 10.0), 0)
