"""Speed and memory, measured side by side in one run.

    python benchmarks/bench.py [--quick] [--png scaling.png]

0. the machine's speed at plain CPython (the best time of ``sum(range(1000))``): a
   yardstick for absolute rates measured on different days or machines, as the
   runtime's own work is mostly interpreter time;
1. the Zenoh round-trip floor: two processes ping-pong on 127.0.0.1 with a payload the
   size of one K = 1 step message, one of them hosting the routing and the other
   connected to it, as the env server and an agent are in a run; the same to three
   echo processes and back (a step's fan-out and fan-in, with no work in it); and that
   again with a step's work in it, each echo spinning for an agent's share of a
   one-trial tick and this process for the env server's (``TICK_WORK``, measured in
   loopback by ``tick.py``): what a distributed step would take if the components cost
   nothing but their work;
2. the distributed step latency with K = 1 (one trial per message) and its ratio to
   that floor and to the fan-out;
3. environment steps per second, loopback, fused (``moomdp run --fused``) and
   distributed, K = 1 and K = 70, of Goldmine and of Predator-Prey (a domain whose
   compiled step draws the preys' moves, and whose agents see through sight tables),
   and the distributed / loopback ratio: the median of rounds that alternate the
   modes, since a shared machine's load changes within minutes; and one Goldmine
   trial's rates over those of the plain-Python DOO-Q of ``plain_dooq.py``, run in the
   same rounds;
4. the peak memory of every process of a distributed 5000-episode DOO-Q trial: RSS,
   and PSS and private (USS), as RSS counts every shared library page in full. The
   agents run the kernels compiled ahead of time when they are built (the line says);
   the env server and orchestrator load numba and LLVM (about 70 MiB of RSS);
5. scaling on loopback: steps/s and one agent's Q-table memory as the miners (3, 6,
   12) and the grid (5, 10, 20, gold scaled with the area) grow; a table and a PNG.

Ratios are what to read: the machine is shared, so absolute rates drift from run to
run, but both sides of a ratio are measured in the same minute. Rates count env steps
while the run runs (startup excluded). ``--quick`` shortens every part.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import timeit
from pathlib import Path

import plain_dooq

from moomdp.app.launch import free_port, run_loopback, run_processes
from moomdp.core import compiled
from moomdp.core.codec import StateCodec
from moomdp.core.config import RunConfig
from moomdp.core.protocol import STATE_COLUMNS, column_bytes, encode
from moomdp.runtime.fused import FusedRun

PING, PONG = "bench/ping", "bench/pong"
TICK_WORK = (29e-6, 16e-6)
"""The work of a one-trial Goldmine tick in seconds, the env server's and each agent's:
``python benchmarks/tick.py --episodes 150`` [2026-12-25 d754b10] gave 29 us of the env
server's handlers (three answers read and checked, the step, the state message) and 16 us
per agent (its message read, its compiled call and its answer)."""


def step_message_size() -> int:
    domain = RunConfig().domain_model.mdp
    codec = StateCodec(domain.dynamic_classes, domain.object_counts)
    objects = codec.encode({"miner": [(2, 3)] * 3, "gold": [(4, 4)] * 6})
    entry = column_bytes(
        STATE_COLUMNS, trial=[0], episode=[1234], step=[56], evaluation=[0], reward=[81.0], done=[0]
    )
    return len(encode("state", "goldmine", tick=123456, objects=objects, **entry))


def spin(seconds: float) -> None:
    """Keep the CPU busy for ``seconds``, as a handler's work does."""
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


def pong(endpoint: str, ident: str, work: float) -> None:
    """A far end of the round trip: echo every ping on its own key, after ``work``
    seconds of spinning, until told to stop."""
    from moomdp.runtime.zenoh_bus import ZenohBus, zenoh_config

    bus = ZenohBus(zenoh_config("client", [endpoint]))
    done = []
    reply = f"{PONG}/{ident}"

    def answer(key: str, payload: bytes) -> None:
        if payload == b"stop":
            done.append(1)
            return
        spin(work)
        bus.publish(reply, payload)

    bus.subscribe(PING, answer, stream=True)
    try:
        while not done:
            bus.dispatch(0.1)
    finally:
        bus.close()


def round_trip_floor(n: int, echoes: int = 1, work: tuple[float, float] = (0.0, 0.0)) -> tuple[float, int]:
    """Median round trip (s) between this process, which routes, and ``echoes`` echo
    processes (a round ends when all have answered), and the payload's size. ``work``:
    the seconds this process spins before each ping, and each echo before it answers."""
    from moomdp.runtime.zenoh_bus import ZenohBus, zenoh_config

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    bus = ZenohBus(zenoh_config("router", listen=[endpoint]))
    procs = [
        subprocess.Popen([sys.executable, __file__, "--pong", endpoint, str(i), str(work[1])])
        for i in range(echoes)
    ]
    try:
        got: set[str] = set()
        bus.subscribe(f"{PONG}/*", lambda k, p: got.add(k), stream=True)
        payload = b"x" * step_message_size()
        deadline = time.monotonic() + 10
        while len(got) < echoes and time.monotonic() < deadline:  # until every echo is subscribed
            bus.publish(PING, payload)
            bus.dispatch(0.05)
        if len(got) < echoes:
            missing = echoes - len(got)
            raise SystemExit(f"bench: {missing} of {echoes} echo processes did not answer within 10 s")
        times = []
        for _ in range(n):
            got.clear()
            start = time.perf_counter()
            spin(work[0])
            bus.publish(PING, payload)
            while len(got) < echoes:
                if bus.dispatch(1.0) == 0 and time.perf_counter() - start > 10:
                    raise SystemExit("bench: an echo process stopped answering for 10 s")
            times.append(time.perf_counter() - start)
        return statistics.median(times), len(payload)
    finally:
        bus.publish(PING, b"stop")
        for proc in procs:
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        bus.close()


MEMORY = ("Rss", "Pss", "Private")


def memory_kib(pid: int) -> dict[str, int]:
    """RSS, PSS and private memory (KiB) of process ``pid`` now."""
    rollup = {}
    for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines()[1:]:
        name, value, *_ = line.split()
        rollup[name.rstrip(":")] = int(value)
    return {
        "Rss": rollup["Rss"],
        "Pss": rollup["Pss"],
        "Private": rollup["Private_Clean"] + rollup["Private_Dirty"],
    }


def distributed(
    config: RunConfig, peaks: dict[str, dict[str, int]] | None = None, secure: bool = True
) -> dict:
    """Run ``config`` as processes, as ``moomdp run`` does (``secure``: behind its access
    control); return its summary (and fill ``peaks``: per process, the highest of each
    :data:`MEMORY` figure sampled, KiB)."""
    stop = threading.Event()

    def watch(procs):
        def poll():
            while not stop.is_set():
                for name, proc in procs.items():
                    try:
                        now = memory_kib(proc.pid)
                    except OSError:
                        continue
                    peak = peaks.setdefault(name, dict.fromkeys(MEMORY, 0))
                    for figure in MEMORY:
                        peak[figure] = max(peak[figure], now[figure])
                time.sleep(0.2)

        threading.Thread(target=poll, daemon=True).start()

    with tempfile.TemporaryDirectory() as out:
        try:
            run_processes(config, Path(out), 60.0, watch if peaks is not None else None, secure=secure)
        finally:
            stop.set()
        return json.loads((Path(out) / "summary.json").read_text())


def loopback(config: RunConfig) -> dict:
    return run_loopback(config).summary()


def fused(config: RunConfig) -> dict:
    return FusedRun(config).run().summary()


def scaling(episodes: int) -> list[tuple[str, int, int, int, float, float]]:
    rows = []
    for grid, miners in [(5, 3), (5, 6), (5, 12), (10, 3), (20, 3)]:
        gold = 6 * (grid // 5) ** 2
        config = RunConfig(
            trials=1,
            episodes=episodes,
            eval_every=episodes,
            learn_cap=500,
            domain_args={"grid": grid, "miners": miners, "gold": gold},
        )
        # a map with more than 256 cells compiles kernels for two-byte codes on first use
        loopback(dataclasses.replace(config, episodes=1, eval_every=1))
        orch_summary, memory = loopback_with_memory(config)
        rows.append(
            (
                f"{grid}x{grid}",
                miners,
                gold,
                orch_summary["env_steps"],
                orch_summary["env_steps_per_second"],
                memory / 2**20,
            )
        )
    return rows


def loopback_with_memory(config: RunConfig) -> tuple[dict, int]:
    """Loopback run; also the Q-table bytes of miner-0 at the end of the trial."""
    from moomdp.runtime.agent_node import AgentNode

    held = {}
    release = AgentNode.release

    def measuring_release(self, trials):
        if self.ident == "miner-0":
            for t in trials:
                held[t] = self.trials[t].agent.table.memory_bytes(self.trials[t].slot)
        release(self, trials)

    AgentNode.release = measuring_release
    try:
        summary = loopback(config)
    finally:
        AgentNode.release = release
    return summary, held[0]


def plot_scaling(rows, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    labels = [f"{g}, {m} miners" for g, m, *_ in rows]
    a.bar(labels, [r[4] for r in rows])
    a.set_ylabel("env steps / s (loopback)")
    b.bar(labels, [r[5] for r in rows], color="tab:orange")
    b.set_ylabel("Q-table MiB (one agent)")
    for ax in (a, b):
        ax.tick_params(axis="x", rotation=30)
    fig.suptitle("DOO-Q scaling with miners and grid size")
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def interpreter_speed() -> float:
    """Seconds of the fastest of 5 repeats of ``sum(range(1000))``."""
    return min(timeit.repeat("sum(range(1000))", number=10_000, repeat=5)) / 10_000


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="short runs everywhere")
    p.add_argument("--png", type=Path, default=Path(__file__).resolve().parent / "scaling.png")
    p.add_argument("--pong", nargs=3, metavar=("ENDPOINT", "ID", "WORK"), help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.pong:
        pong(args.pong[0], args.pong[1], float(args.pong[2]))
        return
    if not args.png.parent.is_dir():  # before the runs, not after ten minutes of them
        p.error(f"--png: no directory {args.png.parent}")
    quick = args.quick

    print(f"0. this machine runs sum(range(1000)) in {interpreter_speed() * 1e6:.1f} us (CPython)")
    floor, size = round_trip_floor(500 if quick else 3000)
    fan_out = round_trip_floor(500 if quick else 3000, echoes=3)[0]
    with_work = round_trip_floor(500 if quick else 3000, echoes=3, work=TICK_WORK)[0]
    print(f"1. Zenoh round-trip floor ({size}-byte payload, two processes): {floor * 1e3:.3f} ms median;")
    print(f"   to three processes and back, as a step's messages go: {fan_out * 1e3:.3f} ms;")
    print(
        f"   the same with a tick's work in it ({TICK_WORK[0] * 1e6:.0f} us here, {TICK_WORK[1] * 1e6:.0f} us"
        f" in each echo): {with_work * 1e3:.3f} ms ({with_work / fan_out:.2f} x the fan-out)"
    )

    rounds = 1 if quick else 3
    episodes = {1: 30 if quick else 100, 70: 5 if quick else 20}
    configs = {
        (domain, k): RunConfig(domain=domain, trials=k, episodes=n)
        for domain in ("goldmine", "predator-prey")
        for k, n in episodes.items()
    }
    for domain in ("goldmine", "predator-prey"):  # loads the kernels, which the first round would pay for
        loopback(RunConfig(domain=domain, trials=1, episodes=2))
        fused(RunConfig(domain=domain, trials=1, episodes=2))
    # per (domain, K), the (loopback, fused, distributed) rates of each round; per round, the plain script's
    modes = (loopback, fused, distributed)
    rates: dict[tuple[str, int], list[tuple[float, ...]]] = {k: [] for k in configs}
    plain = []
    for _ in range(rounds):
        for k, c in configs.items():
            rates[k].append(tuple(mode(c)["env_steps_per_second"] for mode in modes))
        steps, seconds = plain_dooq.run(300 if quick else 2000, seed=1)
        plain.append(steps / seconds)
    latency = 1 / statistics.median(d for *_, d in rates["goldmine", 1])
    print(
        f"2. distributed step latency, Goldmine, K = 1: {latency * 1e3:.3f} ms = {latency / floor:.1f} x"
        f" the floor ({latency / fan_out:.1f} x the fan-out, {latency / with_work:.1f} x with the work)"
    )
    print(f"3. env steps/s, medians of {rounds} rounds, each running loopback, fused, then distributed")
    print("   domain          K        loopback        fused   distributed   distributed/loopback (by round)")
    for (domain, k), runs in rates.items():
        loop, fast, dist = (statistics.median(r[i] for r in runs) for i in range(3))
        ratio = statistics.median(d / r for r, _, d in runs)
        each = ", ".join(f"{d / r:.2f}" for r, _, d in runs)
        print(
            f"   {domain:<15} {k:<3} {loop:>13,.0f} {fast:>12,.0f}  {dist:>12,.0f}   {ratio:>6.2f} ({each})",
            flush=True,
        )
    for mode, i in (("loopback", 0), ("fused", 1), ("distributed", 2)):
        each = [r[i] / p for r, p in zip(rates["goldmine", 1], plain)]
        print(
            f"   Goldmine, K = 1, {mode} / the plain script (benchmarks/plain_dooq.py,"
            f" {statistics.median(plain):,.0f} steps/s): {statistics.median(each):.3f}"
            f" ({', '.join(f'{x:.3f}' for x in each)})"
        )

    peaks: dict[str, dict[str, int]] = {}
    episodes = 500 if quick else 5000
    distributed(RunConfig(trials=1, episodes=episodes), peaks)
    why_not = compiled.built()[1]
    print(f"4. peak memory (MiB) of a {episodes}-episode DOO-Q trial: RSS / PSS / private")
    print(f"   (agents' kernels: {why_not or 'compiled ahead of time'})")
    for name, peak in sorted(peaks.items()):
        print(f"   {name:<14}" + " / ".join(f"{peak[figure] / 1024:.0f}" for figure in MEMORY))

    rows = scaling(5 if quick else 20)
    print("5. scaling (loopback, learning episodes capped at 500 steps)")
    print("   grid    miners  gold   env steps   steps/s   Q-table MiB (miner-0)")
    for grid, miners, gold, steps, rate, mib in rows:
        print(f"   {grid:<7} {miners:>6} {gold:>5} {steps:>11,} {rate:>9,.0f} {mib:>12.1f}")
    plot_scaling(rows, args.png)
    print(f"   plot: {args.png}")


if __name__ == "__main__":
    main()
