"""Zenoh's own access control and TLS, with the example configs under deploy/."""

import subprocess
import time
from pathlib import Path

import pytest
from conftest import SMALL, moomdp, one_line_error, spawn

from moomdp.launch import free_port, wait_for_port
from moomdp.zenoh_bus import BusError, ZenohBus, zenoh_config

DEPLOY = Path(__file__).resolve().parents[1] / "deploy"
USERS = dict(line.split(":", 1) for line in (DEPLOY / "credentials.txt").read_text().split())


def client_config(tmp_path: Path, endpoint: str, user: str) -> Path:
    text = (DEPLOY / "client-usrpwd.json5").read_text()
    text = text.replace("tcp/ROUTER-HOST:7447", endpoint)
    text = text.replace(
        'user: "miner-0", password: "change-me-0"', f'user: "{user}", password: "{USERS[user]}"'
    )
    path = tmp_path / f"{user}.json5"
    path.write_text(text)
    return path


@pytest.fixture
def acl_router(tmp_path):
    port = free_port()
    text = (DEPLOY / "router-acl.json5").read_text()
    text = text.replace("tcp/0.0.0.0:7447", f"tcp/127.0.0.1:{port}")
    text = text.replace("deploy/credentials.txt", str(DEPLOY / "credentials.txt"))
    (tmp_path / "router.json5").write_text(text)
    router = spawn("router", "--zenoh-config", str(tmp_path / "router.json5"))
    wait_for_port(port, 10, router)
    yield f"tcp/127.0.0.1:{port}"
    router.terminate()
    router.wait(10)


def test_acl_router_lets_each_user_put_only_on_its_own_keys(acl_router, tmp_path):
    out = tmp_path / "out"
    conf = {u: client_config(tmp_path, acl_router, u) for u in USERS}
    procs = {
        "orchestrator": spawn(
            "orchestrator",
            "--run-id",
            "acl",
            "--zenoh-config",
            str(conf["orchestrator"]),
            *SMALL,
            "--out",
            str(out),
        ),
        "env-server": spawn("env-server", "--run-id", "acl", "--zenoh-config", str(conf["env-server"])),
    }
    for i in range(3):
        procs[f"miner-{i}"] = spawn(
            "agent", "--agent", f"miner-{i}", "--run-id", "acl", "--zenoh-config", str(conf[f"miner-{i}"])
        )
    # a rogue client, logged in as miner-1, acting for miner-0 and for the env server
    rogue = ZenohBus(zenoh_config("client", config_file=str(conf["miner-1"])))
    try:
        for _ in range(300):
            for key in (
                "moomdp/acl/action/miner-0",
                "moomdp/acl/state",
                "moomdp/acl/config",
                "moomdp/acl/action/miner-1",
            ):
                rogue.publish(key, b"\x00forged")
            time.sleep(0.01)
    finally:
        rogue.close()
    errors = {}
    for name, proc in procs.items():
        _, errors[name] = proc.communicate(timeout=120)
        assert proc.returncode == 0, (name, errors[name])
    loopback = moomdp("run", "--loopback", *SMALL, "--run-id", "acl", "--out", str(tmp_path / "loop"))
    assert loopback.returncode == 0, loopback.stderr
    assert (out / "results.csv").read_text() == (tmp_path / "loop" / "results.csv").read_text()
    # its own action key reached the env server (and was rejected as garbage) ...
    assert "rejected a message on moomdp/acl/action/miner-1: undecodable" in errors["env-server"]
    # ... the others never reached anyone
    assert "action/miner-0" not in errors["env-server"]
    assert not any("moomdp/acl/state" in e or "moomdp/acl/config" in e for e in errors.values())


def test_wrong_password_is_refused(acl_router, tmp_path):
    bad = client_config(tmp_path, acl_router, "miner-0")
    bad.write_text(bad.read_text().replace(USERS["miner-0"], "wrong"))
    done = moomdp("agent", "--agent", "miner-0", "--zenoh-config", str(bad), timeout=60)
    assert done.returncode == 1 and "cannot open a Zenoh session" in one_line_error(done, done.stderr)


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
