"""How fast a distributed run notices a killed component and gets going again.

    python benchmarks/recovery.py [--repeat 3]

Each repetition starts a router, the env server, three agents and the orchestrator on
127.0.0.1 with checkpoints every 10 episodes, SIGKILLs one component mid-run,
restarts it at once, and reads the orchestrator's log as it comes:

* detection: from the kill to the orchestrator's "left; pausing" (liveliness token gone);
* recovery: from the kill to "every component is back" (restarted, configured and
  rolled back to the last checkpoint).
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import tempfile
import threading
import time
from pathlib import Path

from moomdp.app.launch import cli_process, free_port, wait_for_port

RUN = ["--trials", "2", "--episodes", "400", "--eval-every", "100", "--checkpoint-every", "10"]


def spawn(*args: str, **kw) -> subprocess.Popen:
    return cli_process(args, text=True, **kw)


def once(victim: str, tmp: Path) -> tuple[float, float]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = spawn("router", "--listen", endpoint)
    wait_for_port(int(endpoint.rsplit(":", 1)[1]), 10, router)
    common = ["--run-id", "bench", "--connect", endpoint]
    state = ["--state-dir", str(tmp / "state")]
    cmds = {
        "env-server": ["env-server", *common, *state],
        **{f"miner-{i}": ["agent", "--agent", f"miner-{i}", *common, *state] for i in range(3)},
    }
    procs = {name: spawn(*cmd, stderr=subprocess.DEVNULL) for name, cmd in cmds.items()}
    orch = spawn("orchestrator", *common, *RUN, "--out", str(tmp / "out"), stderr=subprocess.PIPE)
    seen: dict[str, float] = {}

    def read() -> None:
        for line in orch.stderr:
            if "left; pausing" in line:
                seen.setdefault("left", time.monotonic())
            if "every component is back" in line:
                seen.setdefault("back", time.monotonic())

    threading.Thread(target=read, daemon=True).start()
    try:
        time.sleep(5)
        killed = time.monotonic()
        os.kill(procs[victim].pid, signal.SIGKILL)
        procs[victim].wait()
        procs[victim] = spawn(*cmds[victim], "--resume", stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 60
        while "back" not in seen and time.monotonic() < deadline:
            time.sleep(0.005)
        return seen["left"] - killed, seen["back"] - killed
    finally:
        for proc in [orch, *procs.values(), router]:
            proc.terminate()
        for proc in [orch, *procs.values(), router]:
            proc.wait(10)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeat", type=int, default=3)
    args = p.parse_args()
    print(f"{'killed':<12} {'detection ms (median)':>22} {'recovery ms (median)':>21}   runs")
    for victim in ("miner-1", "env-server"):
        times = []
        for _ in range(args.repeat):
            with tempfile.TemporaryDirectory() as tmp:
                times.append(once(victim, Path(tmp)))
        detect = statistics.median(t[0] for t in times) * 1e3
        recover = statistics.median(t[1] for t in times) * 1e3
        print(f"{victim:<12} {detect:>22.0f} {recover:>21.0f}   {args.repeat}", flush=True)


if __name__ == "__main__":
    main()
