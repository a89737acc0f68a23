"""Zenoh's own authentication and access control, as ``moomdp secure-config`` and every
``moomdp run`` set them up, and TLS with the example configs under deploy/."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import SMALL, loopback_results, moomdp, one_line_error, spawn, wait_into_run
from test_recovery import RUN as CHECKPOINTED  # a run with checkpoints, long enough to kill an agent in

from moomdp.app.launch import free_port, wait_for_port
from moomdp.core.protocol import Keys, encode
from moomdp.runtime.zenoh_bus import BusError, ZenohBus, zenoh_config

DEPLOY = Path(__file__).resolve().parents[1] / "deploy"
AGENTS = ["miner-0", "miner-1", "miner-2"]


def secure_config(tmp_path: Path, run_id: str, run: list[str]) -> tuple[Path, str]:
    """``moomdp secure-config`` for ``run`` on a free port: its directory and endpoint."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    where = tmp_path / "access"
    done = moomdp("secure-config", "--run-id", run_id, *run, "--router-listen", endpoint, "--out", str(where))
    assert done.returncode == 0, done.stderr
    return where, endpoint


@pytest.fixture
def secured(tmp_path):
    """A router started with a secure-config of SMALL for run ``acl``."""
    where, endpoint = secure_config(tmp_path, "acl", SMALL)
    router = spawn("router", "--zenoh-config", str(where / "router.json5"))
    wait_for_port(int(endpoint.rsplit(":", 1)[1]), 10, router)
    yield where, endpoint
    router.terminate()
    router.wait(10)


def start(where: Path, run_id: str, run: list[str], out: Path, state: Path) -> dict:
    def joins(name):
        return ["--run-id", run_id, "--zenoh-config", str(where / f"{name}.json5")]

    return {
        "orchestrator": spawn("-v", "orchestrator", *joins("orchestrator"), *run, "--out", str(out)),
        "env-server": spawn("env-server", *joins("env-server"), "--state-dir", str(state)),
        **{a: spawn("agent", "--agent", a, *joins(a), "--state-dir", str(state)) for a in AGENTS},
    }


def forge(bus: ZenohBus, run_id: str) -> None:
    """Everything a component of the run could send, sent by someone else."""
    keys = Keys(run_id)
    forged = {
        keys.action("miner-0"): encode(
            "action", run_id, agent="miner-0", tick=5, actions=b"\x00", entries=[0]
        ),
        keys.state: b"\x00forged",
        keys.result: encode("result", run_id, trials=[(0, 40, 7, 600.0, 599.0, 12345.0)]),
        keys.episodes: encode("episodes", run_id, trials=[[0, 1, 0, 0]]),
        keys.config: b"\x00forged",
        keys.control: encode("control", run_id, cmd="stop"),
        keys.report("env-server"): encode("report", run_id, id="env-server", rejected={}, dropped=0),
        keys.ack("env-server"): encode(
            "ack", run_id, id="env-server", op="checkpoint", checkpoint=0, sha="x"
        ),
        keys.report("miner-1"): encode("report", run_id, id="env-server", rejected={}, dropped=0),
        keys.action("miner-1"): b"\x00forged",  # its own key: the env server sees it, and rejects it
    }
    tokens = [
        bus.declare_token(keys.alive("orchestrator", "fake")),
        bus.declare_token(keys.alive("agent", "miner-0")),
    ]
    for _ in range(100):
        for key, payload in forged.items():
            bus.publish(key, payload)
        time.sleep(0.01)
    for token in tokens:
        token.undeclare()


def test_a_secured_run_drops_a_rogue_agent_s_forgeries_and_refuses_strangers(secured, tmp_path):
    where, endpoint = secured
    out = tmp_path / "out"
    procs = start(where, "acl", SMALL, out, tmp_path / "state")
    with pytest.raises(BusError, match="Unable to connect"):  # no credentials: no session
        ZenohBus(zenoh_config("client", [endpoint]))
    rogue = ZenohBus(zenoh_config("client", config_file=str(where / "miner-1.json5")))
    try:
        steps = []  # miner-1's user may read the steps: forge once they flow
        rogue.subscribe(Keys("acl").state, lambda k, p: steps.append(p))
        deadline = time.monotonic() + 60
        while not steps and time.monotonic() < deadline:
            rogue.dispatch(0.1)
        forge(rogue, "acl")
    finally:
        rogue.close()
    errors = {}
    for name, proc in procs.items():
        _, errors[name] = proc.communicate(timeout=120)
        assert proc.returncode == 0, (name, errors[name])
    loopback = moomdp("run", "--loopback", *SMALL, "--run-id", "acl", "--out", str(tmp_path / "loop"))
    assert loopback.returncode == 0, loopback.stderr
    assert (out / "results.csv").read_text() == (tmp_path / "loop" / "results.csv").read_text()
    # only its own keys reached anyone: its action key the env server, which rejected
    # the garbage, and its report key the orchestrator, which rejected a report for
    # another component; every component reported
    rejected = json.loads((out / "summary.json").read_text())["rejected_messages"]
    assert rejected == {
        "orchestrator": {"moomdp/acl/report/miner-1 sent on another component's key": 100},
        "env-server": {"moomdp/acl/action/miner-1 undecodable": 100},
        **{name: {} for name in AGENTS},
    }


def test_the_config_files_are_the_owner_s_alone(tmp_path):
    where, _ = secure_config(tmp_path, "modes", ["--miners", "2"])
    names = sorted(p.name for p in where.iterdir())
    assert names == sorted(
        ["credentials.txt", "router.json5", "env-server.json5", "orchestrator.json5", "watch.json5"]
        + ["miner-0.json5", "miner-1.json5"]
    )
    assert where.stat().st_mode & 0o777 == 0o700
    assert all(p.stat().st_mode & 0o777 == 0o600 for p in where.iterdir())
    passwords = [line.split(":", 1)[1] for line in (where / "credentials.txt").read_text().split()]
    assert len(set(passwords)) == 5 and all(len(p) >= 32 for p in passwords)


def test_a_wrong_password_says_authentication_failed(secured, tmp_path):
    where, _ = secured
    bad = tmp_path / "bad.json5"
    config = json.loads((where / "miner-0.json5").read_text())
    config["transport"]["auth"]["usrpwd"]["password"] = "wrong"
    bad.write_text(json.dumps(config))
    done = moomdp("agent", "--agent", "miner-0", "--zenoh-config", str(bad), timeout=60)
    assert done.returncode == 1
    assert "authentication failed; check user and password" in one_line_error(done, done.stderr)


def test_a_secured_run_with_checkpoints_survives_a_killed_agent(tmp_path, tmp_path_factory):
    where, endpoint = secure_config(tmp_path, "acl-ck", CHECKPOINTED)
    router = spawn("router", "--zenoh-config", str(where / "router.json5"))
    wait_for_port(int(endpoint.rsplit(":", 1)[1]), 10, router)
    try:
        procs = start(where, "acl-ck", CHECKPOINTED, tmp_path / "out", tmp_path / "state")
        wait_into_run(procs["orchestrator"], 3)
        assert procs["miner-1"].poll() is None, "the run ended before the kill"
        os.kill(procs["miner-1"].pid, signal.SIGKILL)
        procs["miner-1"].wait()
        again = ["--run-id", "acl-ck", "--zenoh-config", str(where / "miner-1.json5")]
        procs["miner-1"] = spawn(
            "agent", "--agent", "miner-1", *again, "--state-dir", str(tmp_path / "state"), "--resume"
        )
        for name, proc in procs.items():
            _, err = proc.communicate(timeout=180)
            assert proc.returncode == 0, (name, err)
    finally:
        router.terminate()
        router.wait(10)
    assert (tmp_path / "out" / "results.csv").read_text() == loopback_results(tmp_path_factory, CHECKPOINTED)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert set(summary["rejected_messages"]) == {"orchestrator", "env-server", *AGENTS}


def test_a_default_run_admits_only_its_own_components(tmp_path):
    """moomdp run secures itself: a stranger cannot log in, and the watch
    configuration it names lets a viewer see the steps but not send any."""
    run = subprocess.Popen(
        [sys.executable, "-m", "moomdp", "run", *SMALL, "--run-id", "own", "--out", str(tmp_path / "out")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    line = run.stderr.readline()
    assert line.startswith("moomdp run: watch it with: moomdp watch --run-id own --zenoh-config "), line
    watch_config = line.split("--zenoh-config ")[1].strip()
    assert Path(watch_config).stat().st_mode & 0o777 == 0o600
    endpoint = json.loads(Path(watch_config).read_text())["connect"]["endpoints"][0]
    wait_for_port(int(endpoint.rsplit(":", 1)[1]), 30, run)
    with pytest.raises(BusError, match="Unable to connect"):
        ZenohBus(zenoh_config("client", [endpoint]))
    viewer = ZenohBus(zenoh_config("client", config_file=watch_config))
    rogue = ZenohBus(
        zenoh_config("client", config_file=watch_config)
    )  # another session: the router judges it
    seen, steps = [], []
    try:
        viewer.subscribe(Keys("own").view, lambda k, p: seen.append(p))
        viewer.subscribe(Keys("own").state, lambda k, p: steps.append(p))  # the agents' feed: denied
        forge(rogue, "own")
        deadline = time.monotonic() + 10
        while not seen and time.monotonic() < deadline:
            viewer.dispatch(0.1)
    finally:
        viewer.close()
        rogue.close()
    _, err = run.communicate(timeout=120)
    assert run.returncode == 0, err
    assert seen and not steps  # the viewer saw the view, not the lockstep's state messages
    loopback = moomdp("run", "--loopback", *SMALL, "--run-id", "own", "--out", str(tmp_path / "loop"))
    assert loopback.returncode == 0, loopback.stderr
    assert (tmp_path / "out" / "results.csv").read_text() == (tmp_path / "loop" / "results.csv").read_text()
    rejected = json.loads((tmp_path / "out" / "summary.json").read_text())["rejected_messages"]
    assert not any(rejected.values()), rejected  # nothing it sent reached a component
    assert not Path(watch_config).exists()  # the run's credentials went with it


def test_tls_router_refuses_plain_tcp_and_accepts_a_certified_client(tmp_path):
    certs = tmp_path / "certs"
    subprocess.run([str(DEPLOY / "make-certs.sh"), str(certs)], check=True, capture_output=True)
    port = free_port()
    router_conf = (
        (DEPLOY / "router-tls.json5").read_text().replace("tls/0.0.0.0:7447", f"tls/localhost:{port}")
    )
    client_conf = (
        (DEPLOY / "client-tls.json5").read_text().replace("tls/ROUTER-HOST:7447", f"tls/localhost:{port}")
    )
    for name, text in (("router.json5", router_conf), ("client.json5", client_conf)):
        (tmp_path / name).write_text(text.replace("certs/", f"{certs}/"))
    router = spawn("router", "--zenoh-config", str(tmp_path / "router.json5"))
    try:
        wait_for_port(port, 10, router)
        with pytest.raises(BusError, match="cannot open a Zenoh session"):
            ZenohBus(zenoh_config("client", [f"tcp/127.0.0.1:{port}"]))
        bus = ZenohBus(zenoh_config("client", config_file=str(tmp_path / "client.json5")))
        got = []
        bus.subscribe("moomdp/tls/ping", lambda k, p: got.append(p))
        time.sleep(0.3)
        bus.publish("moomdp/tls/ping", b"over tls")
        deadline = time.monotonic() + 5
        while not got and time.monotonic() < deadline:
            bus.dispatch(0.1)
        bus.close()
        assert got == [b"over tls"]
    finally:
        router.terminate()
        router.wait(10)


def test_a_slow_viewer_and_a_suspended_one_change_nothing(tmp_path):
    """Viewers get a droppable copy of the steps: one that takes 0.1 s per sample and
    a ``moomdp watch`` stopped with SIGSTOP hold no step back and change no result."""
    run = subprocess.Popen(
        [sys.executable, "-m", "moomdp", "run", *SMALL, "--run-id", "slow", "--out", str(tmp_path / "out")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    watch_config = run.stderr.readline().split("--zenoh-config ")[1].strip()
    endpoint = json.loads(Path(watch_config).read_text())["connect"]["endpoints"][0]
    wait_for_port(int(endpoint.rsplit(":", 1)[1]), 30, run)
    watcher = spawn("watch", "--run-id", "slow", "--zenoh-config", watch_config)
    slow = ZenohBus(zenoh_config("client", config_file=watch_config))
    samples = []

    def dawdle(key: str, payload: bytes) -> None:
        samples.append(key)
        time.sleep(0.1)

    try:
        for key in (Keys("slow").view, Keys("slow").result, Keys("slow").config, Keys("slow").control):
            slow.subscribe(key, dawdle)
        time.sleep(1)
        watcher.send_signal(signal.SIGSTOP)
        while run.poll() is None:
            slow.dispatch(0.1)
        _, err = run.communicate(timeout=120)
    finally:
        slow.close()
        watcher.kill()
        watcher.wait()
    assert run.returncode == 0, err
    assert samples
    loopback = moomdp("run", "--loopback", *SMALL, "--run-id", "slow", "--out", str(tmp_path / "loop"))
    assert loopback.returncode == 0, loopback.stderr
    assert (tmp_path / "out" / "results.csv").read_text() == (tmp_path / "loop" / "results.csv").read_text()
