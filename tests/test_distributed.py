"""Separate OS processes over a real Zenoh router on 127.0.0.1: the same numbers as
loopback, whichever way the components are started, even under a flood of garbage."""

import json
import os
import random
import signal
import subprocess
import sys
import time

import msgpack
import pytest
from conftest import SMALL, loopback_results, moomdp, one_line_error, spawn, wait_into_run

from moomdp.app.cli import config_from_args, parser
from moomdp.app.launch import free_port, run_processes, wait_for_port
from moomdp.core.protocol import MAX_PAYLOAD, Keys, encode
from moomdp.runtime.zenoh_bus import ZenohBus, zenoh_config

ENDLESS = ["--trials", "1", "--episodes", "100000"]  # a run that ends only by a fault


@pytest.fixture(scope="module")
def loopback_csv(tmp_path_factory):
    return loopback_results(tmp_path_factory, SMALL)


def test_run_as_processes_matches_loopback(tmp_path, loopback_csv):
    done = moomdp("run", *SMALL, "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "results.csv").read_text() == loopback_csv
    assert "discounted return" in done.stdout
    assert (tmp_path / "learning_curves.png").stat().st_size > 10_000


def test_processes_run_the_package_the_command_started_from(tmp_path, loopback_csv):
    """Not a ``moomdp`` in the working directory, as a checkout beside an installed
    package would be: here one that fails on import."""
    (tmp_path / "moomdp").mkdir()
    (tmp_path / "moomdp" / "__init__.py").write_text("raise SystemExit('the wrong moomdp')\n")
    done = subprocess.run(
        [sys.executable, "-P", "-m", "moomdp", "run", *SMALL, "--out", "out"],
        cwd=tmp_path, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "the wrong moomdp" not in done.stderr
    assert (tmp_path / "out" / "results.csv").read_text() == loopback_csv


@pytest.mark.parametrize("checkpoints", [False, True])
def test_the_env_server_routes_a_run_unless_it_takes_checkpoints(tmp_path, loopback_csv, checkpoints):
    """A run that can survive a dead component meets at a router process, which
    outlives any of them; one that cannot meets at the env server, one hop shorter.
    Only the lockstep polls: the orchestrator is not given ``--spin-ms``."""
    flags = [*SMALL, *(["--checkpoint-every", "20"] if checkpoints else [])]
    procs = {}
    config = config_from_args(parser().parse_args(["run", *flags]))
    run_processes(config, tmp_path, 60.0, procs.update, bus_flags=["--spin-ms", "1"])
    components = ["env-server", "miner-0", "miner-1", "miner-2", "orchestrator"]
    assert sorted(procs) == sorted(components + ["router"] * checkpoints)
    polling = sorted(name for name, proc in procs.items() if "--spin-ms" in proc.args)
    assert polling == ["env-server", "miner-0", "miner-1", "miner-2"]
    assert (tmp_path / "results.csv").read_text() == loopback_csv


def test_a_killed_env_server_that_routes_ends_the_run_with_its_name(tmp_path):
    """The others lose their router with it: they must still say who left, not hang."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    env = spawn("env-server", "--run-id", "run", "--listen", endpoint)
    wait_for_port(int(endpoint.rsplit(":", 1)[1]), 10, env, "the env server")
    common = ["--run-id", "run", "--connect", endpoint]
    orch = spawn("-v", "orchestrator", *common, *ENDLESS, "--out", str(tmp_path))
    agents = [spawn("agent", "--agent", f"miner-{i}", *common) for i in range(3)]
    wait_into_run(orch, 1)
    os.kill(env.pid, signal.SIGKILL)
    _, err = orch.communicate(timeout=30)
    assert orch.returncode == 1
    line = one_line_error(orch, err)
    assert line.endswith("left the run before it ended"), line
    for who in ["env-server (env-server)", "miner-0 (agent)", "miner-1 (agent)", "miner-2 (agent)"]:
        assert who in line
    for proc in agents:
        _, err = proc.communicate(timeout=30)
        assert proc.returncode == 1
        assert "orchestrator" in one_line_error(proc, err)
    env.wait(10)


def garbage(endpoint, run_id, seconds, components):
    """Once ``components`` of the run have joined (so that every one receives some),
    publish malformed and hostile messages on every key of the run for ``seconds``:
    random bytes, another schema version, another run, wrong types, stale steps,
    actions for other agents and oversized payloads."""
    keys = Keys(run_id)
    kinds = {
        keys.state: "state", keys.action("miner-0"): "action", keys.action("miner-1"): "action",
        keys.action("intruder"): "action", keys.episodes: "episodes", keys.result: "result",
        keys.config: "config", keys.ready("miner-0"): "ready", keys.control: "control",
        keys.ack("miner-0"): "ack",
    }  # fmt: skip
    rng = random.Random(0)
    bus = ZenohBus(zenoh_config("client", [endpoint]))
    sent = rounds = 0
    try:
        joined = time.monotonic() + 60
        while len(bus.live_tokens(keys.alive_all, timeout=1.0)) < components:
            assert time.monotonic() < joined, "the run's components never all joined"
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            for key, kind in kinds.items():
                for payload in (
                    rng.randbytes(rng.randrange(1, 64)),
                    msgpack.packb({"v": 99, "kind": kind, "run": run_id}),
                    encode(kind, "another-run", tick=1, trials=[]),
                    encode(kind, run_id, tick="one", trials=7, id=3, cmd=[], config=None),
                    encode(kind, run_id, agent="miner-1", tick=0, actions=b"\x01", entries=[0]),  # stale
                ):
                    bus.publish(key, payload)
                    sent += 1
            rounds += 1
            if rounds % 50 == 1:
                bus.publish(keys.state, b"\x00" * (MAX_PAYLOAD + 1))
                sent += 1
            time.sleep(0.001)
    finally:
        bus.close()
    return sent


@pytest.mark.parametrize("order", ["orchestrator-first", "orchestrator-last"])
def test_components_started_by_hand_in_any_order_match_loopback(router, tmp_path, loopback_csv, order):
    common = ["--run-id", "run", "--connect", router]
    parts = {
        "orchestrator": ["orchestrator", *common, *SMALL, "--out", str(tmp_path)],
        "env-server": ["env-server", *common],
        **{f"miner-{i}": ["agent", "--agent", f"miner-{i}", *common] for i in range(3)},
    }
    names = sorted(parts)
    random.Random(order).shuffle(names)
    names.remove("orchestrator")
    names.insert(0 if order == "orchestrator-first" else len(names), "orchestrator")
    procs = {}
    for name in names:
        procs[name] = spawn(*parts[name])
        time.sleep(0.3)
    sent = garbage(router, "run", 2.0, len(parts))
    for name, proc in procs.items():
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, (name, err)
    assert sent > 1000
    assert (tmp_path / "results.csv").read_text() == loopback_csv
    rejected = json.loads((tmp_path / "summary.json").read_text())["rejected_messages"]
    totals = {name: sum(counts.values()) for name, counts in rejected.items()}
    assert set(totals) == {"orchestrator", "env-server", "miner-0", "miner-1", "miner-2"}
    assert all(n > 100 for n in totals.values()), totals
    print(f"sent {sent} hostile messages; rejected per component: {totals}")
    assert rejected["env-server"]["moomdp/run/action/intruder unknown agent"] > 0
    assert rejected["miner-0"]["moomdp/run/state oversized"] > 0


def test_a_killed_agent_stops_the_run_with_its_name(router, tmp_path):
    common = ["--run-id", "run", "--connect", router]
    orch = spawn("-v", "orchestrator", *common, *ENDLESS, "--out", str(tmp_path))
    others = [spawn("env-server", *common)]
    others += [spawn("agent", "--agent", f"miner-{i}", *common) for i in range(3)]
    wait_into_run(orch, 1)
    os.kill(others[2].pid, signal.SIGKILL)
    _, err = orch.communicate(timeout=30)
    assert orch.returncode == 1
    assert "miner-1 (agent) left the run before it ended" in one_line_error(orch, err)
    for proc in others[:2] + others[3:]:
        _, err = proc.communicate(timeout=30)
        assert proc.returncode == 1
        assert "aborted the run: miner-1 (agent) left" in one_line_error(proc, err)
