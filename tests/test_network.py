"""Every component on its own network host (a namespace with its own address, see
``netbed.py``), all meeting at a router on a host of its own: the results of a loopback
run, through a partitioned agent host, a restarted router and a slow, stalling link."""

import sys
import time
from pathlib import Path

import pytest
import yaml
from conftest import loopback_results, one_line_error, wait_for_line, wait_into_run
from netbed import Hosts, unavailable
from test_recovery import RUN  # a run with checkpoints, long enough to act in

ROOT = Path(__file__).resolve().parents[1]
PORT = 7447
AGENTS = ["miner-0", "miner-1", "miner-2"]
HOSTS = ["router", "env-server", *AGENTS, "orchestrator"]
# few ticks, for links where each one costs tens of milliseconds
CAPPED = ["--trials", "2", "--episodes", "6", "--eval-every", "3", "--learn-cap", "40", "--eval-cap", "40"]
LEASE = 10.0
"""Zenoh's default lease: how long a host that vanished without a word counts as there."""

why_not = unavailable()
pytestmark = pytest.mark.skipif(bool(why_not), reason=f"no network hosts here: {why_not}")


@pytest.fixture
def hosts():
    with Hosts(HOSTS) as made:
        yield made


def router_endpoint(hosts: Hosts, port: int = PORT) -> str:
    return f"tcp/{hosts.address('router')}:{port}"


def start_router(hosts: Hosts):
    router = hosts.spawn("router", "router", "--listen", router_endpoint(hosts))
    wait_for_listener(hosts, "router", PORT)
    return router


def wait_for_listener(hosts: Hosts, host: str, port: int, timeout: float = 20.0) -> None:
    """Wait until something on ``host`` accepts TCP connections on ``port`` there."""
    probe = (
        "import socket, sys, time\n"
        f"end = time.monotonic() + {timeout}\n"
        "while time.monotonic() < end:\n"
        f"    if socket.socket().connect_ex(('{hosts.address(host)}', {port})) == 0: sys.exit(0)\n"
        "    time.sleep(0.05)\n"
        "sys.exit(1)\n"
    )
    assert hosts.run_on(host, [sys.executable, "-c", probe]).wait() == 0, f"nothing listens on {host}:{port}"


def start_components(hosts: Hosts, tmp_path: Path, run_id: str, run: list[str], connect: dict | None = None):
    """The env server, the agents and the orchestrator, each on its own host; ``connect``
    overrides the endpoint a component connects to."""
    connect = connect or {}
    state = ["--state-dir", str(tmp_path / "state")]
    commands = {
        "env-server": ["env-server", *state],
        **{a: ["agent", "--agent", a, *state] for a in AGENTS},
        "orchestrator": ["-v", "orchestrator", *run, "--out", str(tmp_path / "out")],
    }
    procs = {}
    for name, command in commands.items():
        endpoint = connect.get(name, router_endpoint(hosts))
        procs[name] = hosts.spawn(
            name, *command, "--run-id", run_id, "--connect", endpoint, "--timeout", "40"
        )
    return procs


def finish(procs: dict, timeout: float = 240) -> dict[str, str]:
    """Wait for every component; assert each exited 0; return their stderr by name."""
    errs = {}
    for name, proc in procs.items():
        _, errs[name] = proc.communicate(timeout=timeout)
        assert proc.returncode == 0, (name, errs[name])
    return errs


@pytest.fixture(scope="module")
def clean_csv(tmp_path_factory):
    return loopback_results(tmp_path_factory, RUN)


@pytest.fixture(scope="module")
def capped_csv(tmp_path_factory):
    return loopback_results(tmp_path_factory, CAPPED)


def compose_commands() -> dict[str, list[str]]:
    """Each component's command in docker-compose.yml, by service."""
    services = yaml.safe_load((ROOT / "docker-compose.yml").read_text())["services"]
    return {name: s["command"] for name, s in services.items() if name != "router"}


def test_the_compose_file_s_run_on_its_own_hosts_matches_loopback(hosts, tmp_path, tmp_path_factory):
    """The processes of docker-compose.yml, each on its own host and with the compose
    file's own flags; only the router's address (the compose service name ``router``
    resolves to nothing here), the output directory and the experiment's size differ."""
    size = ["--trials", "2", "--episodes", "20", "--eval-every", "10"]
    start_router(hosts)
    procs = {}
    for name, command in compose_commands().items():
        command = [arg.replace("tcp/router:7447", router_endpoint(hosts)) for arg in command]
        if command[0] == "orchestrator":
            command = [*command[: command.index("--out")], *size, "--out", str(tmp_path / "out")]
        procs[name] = hosts.spawn(name, *command)
    finish(procs)
    run_id = compose_commands()["orchestrator"][2]
    expected = loopback_results(tmp_path_factory, [*size, "--run-id", run_id])
    assert (tmp_path / "out" / "results.csv").read_text() == expected


def test_a_partitioned_agent_host_pauses_the_run_which_rolls_back_when_it_heals(hosts, tmp_path, clean_csv):
    start_router(hosts)
    procs = start_components(hosts, tmp_path, "partition", RUN)
    orchestrator = procs["orchestrator"]
    wait_into_run(orchestrator, 3)
    assert orchestrator.poll() is None, "the run ended before the cut"
    cut = time.monotonic()
    hosts.cut("miner-1")
    paused = wait_for_line(orchestrator, "miner-1 left; pausing", LEASE + 10)
    time.sleep(2)
    hosts.heal("miner-1")
    healed = time.monotonic()
    back = wait_for_line(orchestrator, "every component is back at checkpoint", 40)
    finish(procs)
    print(f"cut to pause {paused - cut:.1f} s, heal to going on {back - healed:.1f} s")
    assert (tmp_path / "out" / "results.csv").read_text() == clean_csv


def test_a_partitioned_agent_host_without_checkpoints_ends_the_run_naming_it(hosts, tmp_path):
    start_router(hosts)
    procs = start_components(hosts, tmp_path, "lost", ["--trials", "2", "--episodes", "100000"])
    wait_into_run(procs["orchestrator"], 1)
    assert procs["orchestrator"].poll() is None, "the run ended before the cut"
    cut = time.monotonic()
    hosts.cut("miner-2")
    _, err = procs["orchestrator"].communicate(timeout=LEASE + 30)
    assert procs["orchestrator"].returncode == 1
    line = one_line_error(procs["orchestrator"], err)
    assert line.endswith("miner-2 (agent) left the run before it ended"), line
    assert time.monotonic() - cut < 40  # within the components' timeout
    hosts.heal("miner-2")
    for name in ["env-server", *AGENTS]:  # the others end too, none hangs
        procs[name].communicate(timeout=60)
        assert procs[name].returncode != 0 or name == "miner-2", name


def test_a_restarted_router_gives_the_results_of_a_clean_run(hosts, tmp_path, clean_csv):
    router = start_router(hosts)
    procs = start_components(hosts, tmp_path, "router-restart", RUN)
    wait_into_run(procs["orchestrator"], 3)
    assert procs["orchestrator"].poll() is None, "the run ended before the kill"
    router.kill()
    router.wait()
    killed = time.monotonic()
    paused = wait_for_line(procs["orchestrator"], "left; pausing", LEASE + 10)
    time.sleep(2)
    start_router(hosts)
    restarted = time.monotonic()
    back = wait_for_line(procs["orchestrator"], "every component is back at checkpoint", 60)
    finish(procs)
    print(f"kill to pause {paused - killed:.1f} s, restart to going on {back - restarted:.1f} s")
    assert (tmp_path / "out" / "results.csv").read_text() == clean_csv


def test_a_slow_and_stalling_link_changes_nothing_but_the_time(hosts, tmp_path, capped_csv):
    """miner-0 reaches the router through a proxy that delays every byte 20 ms each way
    and freezes for 1.5 s every 4 s: longer than the env server's resend gap of 1 s."""
    start_router(hosts)
    proxy_port, here = PORT + 1, hosts.address("router")
    proxy = hosts.run_on(
        "router",
        [
            sys.executable, str(ROOT / "tests" / "delay_proxy.py"),
            "--listen", f"{here}:{proxy_port}", "--to", f"{here}:{PORT}",
            "--delay-ms", "20", "--stall-every", "4", "--stall-for", "1.5",
        ],
    )  # fmt: skip
    assert proxy.stdout.readline().strip() == "listening"
    slow = {"miner-0": router_endpoint(hosts, proxy_port)}
    started = time.monotonic()
    procs = start_components(hosts, tmp_path, "slow", CAPPED, connect=slow)
    errs = finish(procs)
    resends = errs["env-server"].count("sending its state again")
    print(f"slow link: {time.monotonic() - started:.1f} s, {resends} states sent again")
    assert (tmp_path / "out" / "results.csv").read_text() == capped_csv
    assert "no action from miner-0 for tick" in errs["env-server"]
    assert "sending its state again" in errs["env-server"]
    assert "came again; answering it again" in errs["miner-0"]
