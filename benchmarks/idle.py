"""What a component waiting for its run costs: the CPU of an env server and an agent
that have joined a router and wait for the orchestrator, with the bus's quiet naps and
without them (``QUIET`` set past the measurement), side by side.

    python benchmarks/idle.py [--seconds 30]

A bus with streams looks at them between naps; without quiet naps it wakes every
``NAP`` (0.5 ms) for as long as it waits, as a component does before its run, while a
peer restarts, or between the runs of an experiment.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

from moomdp.app.launch import cli_process, free_port, wait_for_port

LAUNCH = (
    "import sys; import moomdp.runtime.zenoh_bus as bus; bus.QUIET = {quiet}; "
    "from moomdp.app.cli import main; sys.argv[0] = 'moomdp'; main()"
)


def cpu_seconds(pid: int) -> float:
    """User and system CPU time of process ``pid`` so far."""
    fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def waiting(quiet: float, endpoint: str, run_id: str) -> list[subprocess.Popen]:
    """An env server and an agent of run ``run_id`` whose buses go quiet after ``quiet`` s."""
    common = ["--run-id", run_id, "--connect", endpoint]
    code = LAUNCH.format(quiet=quiet)
    return [
        subprocess.Popen(
            [sys.executable, "-c", code, *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        for args in (["env-server", *common], ["agent", "--agent", "miner-0", *common])
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=30.0, help="how long to measure")
    seconds = parser.parse_args().seconds
    port = free_port()
    router = cli_process(["router", "--listen", f"tcp/127.0.0.1:{port}"], stderr=subprocess.DEVNULL)
    wait_for_port(port, 10, router)
    endpoint = f"tcp/127.0.0.1:{port}"
    sides = {
        "quiet naps (the default)": waiting(0.5, endpoint, "quiet"),
        "NAP only": waiting(1e9, endpoint, "nap"),
    }
    try:
        time.sleep(6)  # started, joined and quiet
        before = {side: [cpu_seconds(p.pid) for p in procs] for side, procs in sides.items()}
        time.sleep(seconds)
        for side, procs in sides.items():
            used = [100 * (cpu_seconds(p.pid) - b) / seconds for p, b in zip(procs, before[side])]
            print(f"{side}: env server {used[0]:.2f}%, agent {used[1]:.2f}% of a core over {seconds:g} s")
    finally:
        for proc in [*(p for procs in sides.values() for p in procs), router]:
            proc.terminate()


if __name__ == "__main__":
    main()
