"""What link latency costs a distributed run, and how batching hides it.

    python benchmarks/latency.py [--rounds 2] [--png benchmarks/latency.png]

Every agent reaches the router through a delaying TCP proxy (``tests/delay_proxy.py``,
the same one the network tests use), which holds every byte 0, 1, 5 or 20 ms each
way; the env server and the orchestrator connect to the router directly. Each round
runs every delay once, for K = 1 and K = 70 trials per message, and the table gives
the medians of env steps per second (startup excluded) and, beside them, the rate
relative to the proxy at 0 ms, whose own cost the first line shows against a run
without it. A lockstep tick waits for the slowest agent's answer, so it costs at
least two one-way delays: K = 70 pays them once for 70 steps.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from moomdp.app.flags import config_flags
from moomdp.app.launch import cli_process, free_port, wait_for_port
from moomdp.core.config import RunConfig

HERE = Path(__file__).resolve().parent
PROXY = HERE.parent / "tests" / "delay_proxy.py"
DELAYS_MS = (0, 1, 5, 20)
CAP = 50
EPISODES = {None: 40, 0: 40, 1: 24, 5: 8, 20: 3}
"""Learning episodes per run by delay (None: no proxy), capped at ``CAP`` steps each, so
that every run takes seconds."""


def steps_per_second(delay_ms: float | None, trials: int) -> float:
    """Env steps/s of one DOO-Q run whose agents are ``delay_ms`` from the router
    (None: connected to it directly)."""
    episodes = EPISODES[delay_ms]
    config = RunConfig(
        trials=trials, episodes=episodes, eval_every=episodes, learn_cap=CAP, eval_cap=CAP, run_id="latency"
    )
    router_port, proxy_port = free_port(), free_port()
    router = f"tcp/127.0.0.1:{router_port}"
    procs: list[subprocess.Popen] = []
    with tempfile.TemporaryDirectory() as out:
        try:
            procs.append(cli_process(["router", "--listen", router]))
            wait_for_port(router_port, 30, procs[0])
            agents_connect = router
            if delay_ms is not None:
                proxy = subprocess.Popen(
                    [
                        sys.executable, str(PROXY), "--listen", f"127.0.0.1:{proxy_port}",
                        "--to", f"127.0.0.1:{router_port}", "--delay-ms", str(delay_ms),
                    ],
                    stdout=subprocess.PIPE, text=True,
                )  # fmt: skip
                procs.append(proxy)
                assert proxy.stdout.readline().strip() == "listening"
                agents_connect = f"tcp/127.0.0.1:{proxy_port}"
            common = ["--run-id", config.run_id]
            procs.append(cli_process(["env-server", *common, "--connect", router]))
            for agent in config.agent_ids:
                procs.append(cli_process(["agent", "--agent", agent, *common, "--connect", agents_connect]))
            orchestrator = cli_process(
                ["orchestrator", "--connect", router, *config_flags(config), "--out", out]
            )
            procs.append(orchestrator)
            if orchestrator.wait(600) != 0:
                raise SystemExit(f"latency: the run at {delay_ms} ms failed")
            return json.loads((Path(out) / "summary.json").read_text())["env_steps_per_second"]
        finally:
            for proc in procs:
                proc.terminate()
            for proc in procs:
                proc.wait(10)


def plot(rates: dict[int, dict[float, float]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    for k, by_delay in rates.items():
        delays = list(DELAYS_MS)
        a.plot(delays, [by_delay[d] for d in delays], "o-", label=f"K = {k}")
        b.plot(delays, [by_delay[d] / by_delay[0] for d in delays], "o-", label=f"K = {k}")
    a.set_yscale("log")
    a.set_ylabel("env steps / s")
    b.set_ylabel("relative to 0 ms")
    for ax in (a, b):
        ax.set_xlabel("one-way delay between each agent and the router (ms)")
        ax.legend()
        ax.grid(alpha=0.3)
    fig.suptitle("Distributed DOO-Q over a slow link: steps per second")
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rounds", type=int, default=2, help="runs of every delay (default: %(default)s)")
    p.add_argument("--png", type=Path, default=HERE / "latency.png")
    args = p.parse_args()
    if args.rounds < 1:
        p.error("--rounds must be at least 1")
    if not args.png.parent.is_dir():
        p.error(f"--png: no directory {args.png.parent}")
    ks = (1, 70)
    runs: dict[int, dict[float | None, list[float]]] = {k: {} for k in ks}
    for r in range(args.rounds):
        for k in ks:
            for delay in (None, *DELAYS_MS):
                rate = steps_per_second(delay, k)
                runs[k].setdefault(delay, []).append(rate)
                print(f"round {r + 1}, K = {k}, {delay} ms: {rate:,.0f} steps/s", file=sys.stderr, flush=True)
    rates = {k: {d: statistics.median(v) for d, v in by_delay.items()} for k, by_delay in runs.items()}
    print(f"env steps/s, medians of {args.rounds} rounds (every agent behind the delaying proxy)")
    for k in ks:
        print(f"K = {k}: without the proxy {rates[k][None]:,.0f}")
    print("one-way delay   K = 1 (x 0 ms)       K = 70 (x 0 ms)")
    for d in DELAYS_MS:
        cells = "   ".join(f"{rates[k][d]:>9,.0f} ({rates[k][d] / rates[k][0]:.3f})" for k in ks)
        print(f"{d:>6} ms     {cells}")
    plot(rates, args.png)
    print(f"plot: {args.png}")


if __name__ == "__main__":
    main()
