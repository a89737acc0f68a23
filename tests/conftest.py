import fcntl
import os
import subprocess
import sys
import time

import pytest

from moomdp.app.launch import free_port
from moomdp.core.protocol import Keys
from moomdp.runtime.zenoh_bus import ZenohBus, zenoh_config

SMALL = ["--trials", "2", "--episodes", "40", "--eval-every", "20", "--seed", "3"]


def moomdp(*args: str, timeout: float = 120, **kw) -> subprocess.CompletedProcess:
    """Run the CLI as a user would, in a fresh interpreter."""
    return subprocess.run(
        [sys.executable, "-m", "moomdp", *args], capture_output=True, text=True, timeout=timeout, **kw
    )


def spawn(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "moomdp", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def wait_for_line(proc: subprocess.Popen, text: str, timeout: float) -> float:
    """Read ``proc``'s stderr until a line contains ``text``; return when it came."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if text in line:
            return time.monotonic()
        if not line and proc.poll() is not None:
            break
    raise AssertionError(f"no line with {text!r} within {timeout:g} s")


def wait_into_run(orchestrator: subprocess.Popen, seconds: float, timeout: float = 120) -> None:
    """Wait until an orchestrator started with ``-v`` has every component ready and the
    run started, then ``seconds`` more: a fault before the start would test joining, not
    a run's recovery (3 s in, a checkpoint or more has been taken)."""
    wait_for_line(orchestrator, "components ready; starting", timeout)
    time.sleep(seconds)


def wait_until_joined(endpoint: str, run_id: str, count: int, timeout: float = 60.0) -> None:
    """Wait until ``count`` components of the run have declared their liveliness."""
    bus = ZenohBus(zenoh_config("client", [endpoint]))
    try:
        deadline = time.monotonic() + timeout
        while len(bus.live_tokens(Keys(run_id).alive_all, 1.0)) < count:
            assert time.monotonic() < deadline, f"fewer than {count} components joined run {run_id}"
            time.sleep(0.2)
    finally:
        bus.close()


def run_killing_an_agent(args: list[str], run_id: str, agent: str, cwd=None) -> None:
    """``moomdp run ARGS`` with ``agent``'s process SIGKILLed 7 s in: it must restart the
    agent and end well."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "moomdp", "run", *args, "--run-id", run_id],
        cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    time.sleep(7)
    subprocess.run(["pkill", "-9", "-f", f"agent --agent {agent} --run-id {run_id}"], check=True)
    _, err = proc.communicate(timeout=240)
    assert proc.returncode == 0, err
    assert f"{agent} exited with code -9; restarting it" in err


def one_line_error(proc: subprocess.CompletedProcess | subprocess.Popen, stderr: str) -> str:
    assert "Traceback" not in stderr, stderr
    lines = [line for line in stderr.splitlines() if "error" in line]
    assert lines, stderr
    return lines[-1]


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels(tmp_path_factory):
    """Compile the kernels into numba's on-disk cache once, before any test starts a
    process: the test workers would otherwise each compile them at the same time, a
    minute each on a cold cache, inside the tests' timeouts. One worker compiles while
    the others wait for it, then load the cache."""
    shared = tmp_path_factory.getbasetemp().parent  # one directory for every worker
    with open(shared / "kernels.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        out = shared / "kernels"
        done = moomdp("run", "--loopback", "--trials", "1", "--episodes", "2", "--eval-every", "1",
                      "--out", str(out), timeout=900)  # fmt: skip
        assert done.returncode == 0, done.stderr


_LOOPBACK: dict[tuple[str, ...], str] = {}


def loopback_results(tmp_path_factory, args: list[str]) -> str:
    """results.csv of ``moomdp run --loopback`` with ``args``: what every other way of
    running the same command must reproduce. Run once per session for the same args."""
    if tuple(args) not in _LOOPBACK:
        out = tmp_path_factory.mktemp("loopback")
        done = moomdp("run", "--loopback", *args, "--out", str(out))
        assert done.returncode == 0, done.stderr
        _LOOPBACK[tuple(args)] = (out / "results.csv").read_text()
    return _LOOPBACK[tuple(args)]


@pytest.fixture
def endpoint():
    return f"tcp/127.0.0.1:{free_port()}"


@pytest.fixture
def router(endpoint):
    proc = spawn("router", "--listen", endpoint)
    from moomdp.app.launch import wait_for_port

    wait_for_port(int(endpoint.rsplit(":", 1)[1]), 10, proc)
    yield endpoint
    proc.terminate()
    proc.wait(10)


os.environ.setdefault("PYTHONUNBUFFERED", "1")
