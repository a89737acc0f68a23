"""Wiring components to a bus: one component per process over Zenoh, every component
in one process on the loopback bus, or a whole local run as separate OS processes."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from moomdp.core.config import RunConfig
from moomdp.runtime.bus import Bus, LoopbackBus
from moomdp.runtime.component import Component, RunError, serve

if TYPE_CHECKING:
    from moomdp.runtime.orchestrator import Orchestrator


PACKAGE_ROOT = str(Path(__file__).resolve().parents[2])
"""The directory this process's ``moomdp`` (and its sibling packages) is imported from."""


def cli_process(args: Sequence[str], **popen: Any) -> subprocess.Popen:
    """``moomdp ARGS`` in a new process, on this interpreter and this process's copy of
    the package: ``-P`` keeps the working directory off the path, so a checkout there
    (sources without their kernels compiled ahead of time, or other sources) does not
    replace the installed package the command started from."""
    env = dict(popen.pop("env", os.environ))
    env["PYTHONPATH"] = os.pathsep.join(p for p in (PACKAGE_ROOT, env.get("PYTHONPATH")) if p)
    return subprocess.Popen([sys.executable, "-P", "-m", "moomdp", *args], env=env, **popen)


def run_loopback(
    config: RunConfig, timeout: float = 60.0, progress=None, out: Path | None = None
) -> Orchestrator:
    """Run ``config`` with every component on one in-process bus; return the finished
    orchestrator (its ``rows`` and ``summary()``). Checkpoints go under ``out``."""
    from moomdp.runtime.agent_node import AgentNode
    from moomdp.runtime.env_server import EnvServer
    from moomdp.runtime.orchestrator import Orchestrator

    with tempfile.TemporaryDirectory(prefix="moomdp-") as scratch:
        where = out or Path(scratch)
        bus = LoopbackBus()
        orchestrator = Orchestrator(bus, config, timeout, progress, where / "checkpoints")
        env = EnvServer(bus, config.run_id, timeout, where / "state")
        agents = [
            AgentNode(bus, config.run_id, a, timeout, where / "state", config.hosted_learners)
            for a in config.agent_ids
        ]
        serve(bus, [orchestrator, env, *agents])
        return orchestrator


def run_on_zenoh(make: Callable[[Bus], Component], open_bus: Callable[[], Bus]) -> Component:
    """Open a Zenoh session, run the component ``make`` builds on it, always close it.

    SIGTERM ends the process like Ctrl-C does, through the ``finally``.
    """
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    bus = open_bus()
    try:
        component = make(bus)
        try:
            serve(bus, [component])
        except RunError as exc:
            abort = getattr(component, "abort", None)
            if abort is not None:
                abort(str(exc))
                _linger(bus, component, ABORT_GRACE)
            raise
        return component
    finally:
        bus.close()


ABORT_GRACE = 3.0
MAX_RESTARTS = 3


def _linger(bus: Bus, component: Component, seconds: float) -> None:
    """Keep delivering until ``component`` has finished or ``seconds`` have passed, so
    a last message is out before the session closes."""
    deadline = time.monotonic() + seconds
    while not component.finished and time.monotonic() < deadline:
        try:
            bus.dispatch(0.05)
        except RunError:
            pass


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for_port(port: int, timeout: float, proc: subprocess.Popen, name: str = "the Zenoh router") -> None:
    """Wait until process ``proc`` (``name``) accepts connections on ``port``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RunError(f"{name} exited with code {proc.returncode} before listening")
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.05)
    raise RunError(f"{name} did not listen on 127.0.0.1:{port} within {timeout:g} s")


def run_processes(
    config: RunConfig,
    out: Path,
    timeout: float,
    started: Callable[[dict[str, subprocess.Popen]], None] | None = None,
    bus_flags: Sequence[str] = (),
    secure: bool = True,
) -> None:
    """Start the env server, one agent node per agent and the orchestrator as separate
    processes on 127.0.0.1; wait for the orchestrator; stop them all. With checkpoints,
    the components meet at a router process of their own, which outlives any of them;
    without, at the env server, which then routes the steps itself: a step
    then crosses one link each way instead of two.
    ``secure``: the router admits only the run's components, each logged in with its
    own password and allowed only what its role needs (:mod:`moomdp.runtime.access`); the
    configurations live in a private temporary directory for the run's length.
    ``started`` gets the processes by name once all are running (for measurements);
    ``bus_flags`` go to the components in the lockstep, the env server and the agents
    (``--spin-ms``).

    Raises:
        RunError: a process failed (named), or a wait timed out.
    """
    with tempfile.TemporaryDirectory(prefix="moomdp-access-") as access:  # mode 0700
        _run_processes(config, out, timeout, started, bus_flags, Path(access) if secure else None)


def _run_processes(
    config: RunConfig,
    out: Path,
    timeout: float,
    started: Callable[[dict[str, subprocess.Popen]], None] | None,
    bus_flags: Sequence[str],
    access: Path | None,
) -> None:
    from moomdp.app.flags import config_flags
    from moomdp.learners.learner import load
    from moomdp.runtime.access import write_secure_setup

    for spec in config.hosted_learners:  # a typo ends the run here, before any process starts
        load(spec)

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    port = int(endpoint.rsplit(":", 1)[1])
    if access is not None:
        write_secure_setup(access, config.run_id, config.agent_ids, endpoint, endpoint)
        print(
            f"moomdp run: watch it with: moomdp watch --run-id {config.run_id} "
            f"--zenoh-config {access / 'watch.json5'}",
            file=sys.stderr,
        )

    def joins(name: str) -> list[str]:
        """How component ``name`` reaches the others."""
        return (
            ["--connect", endpoint] if access is None else ["--zenoh-config", str(access / f"{name}.json5")]
        )

    routes = ["--listen", endpoint] if access is None else ["--zenoh-config", str(access / "router.json5")]
    common = ["--run-id", config.run_id, "--timeout", str(timeout)]
    state = ["--state-dir", str(out / "state")]
    learners = [a for spec in config.hosted_learners for a in ("--learner", spec)]
    procs: dict[str, subprocess.Popen] = {}
    try:
        if config.checkpoint_every:
            procs["router"] = cli_process(["router", *routes])
            wait_for_port(port, timeout, procs["router"])
            env_server = ["env-server", *common, *joins("env-server"), *bus_flags, *state]
        else:
            env_server = ["env-server", *common, *bus_flags, *routes, *state]
            procs["env-server"] = cli_process(env_server)
            wait_for_port(port, timeout, procs["env-server"], "the env server")
        commands = {
            "env-server": env_server,
            **{
                agent: ["agent", "--agent", agent, *common, *joins(agent), *bus_flags, *state, *learners]
                for agent in config.agent_ids
            },
            "orchestrator": [
                "orchestrator", *common, *joins("orchestrator"), *config_flags(config), "--out", str(out)
            ],
        }  # fmt: skip
        for name, command in commands.items():
            if name not in procs:
                procs[name] = cli_process(command)
        if started is not None:
            started(procs)
        restarts = dict.fromkeys(commands, 0)
        while procs["orchestrator"].poll() != 0:
            for name, proc in procs.items():
                if name == "router" or proc.poll() in (None, 0):
                    continue
                # With checkpoints, a dead component is restarted and the run rolls back;
                # the orchestrator resumes from its last committed checkpoint.
                if not config.checkpoint_every or restarts[name] >= MAX_RESTARTS:
                    raise RunError(f"{name} exited with code {proc.returncode}")
                restarts[name] += 1
                print(
                    f"moomdp run: {name} exited with code {proc.returncode}; restarting it", file=sys.stderr
                )
                again = ["orchestrator", *common, *joins("orchestrator"), "--resume", str(out)]
                again = again if name == "orchestrator" else None
                procs[name] = cli_process(again or commands[name])
            time.sleep(0.05)
        for name, proc in procs.items():
            try:
                code = 0 if name == "router" else proc.wait(timeout)
            except subprocess.TimeoutExpired:
                raise RunError(f"{name} did not exit within {timeout:g} s after the run ended") from None
            if code != 0:
                raise RunError(f"{name} exited with code {code}")
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.terminate()
        for proc in procs.values():
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
