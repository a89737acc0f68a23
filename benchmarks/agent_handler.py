"""An agent node's state handler in a loop, its caches warm: the cost of its own code.

    python benchmarks/agent_handler.py [--episodes 30] [--rounds 3]

Records every message miner-0 receives in a one-trial loopback run (Goldmine DOO-Q),
then, in a fresh process with the kernels compiled ahead of time (as an agent process
runs them), feeds them to a new agent node in order and times its state handler. The
node answers as it did in the run, so each tick is a real one. Printed: the mean time of
a state message's handling, per round. ``step_timing.py`` gives the same handler's cost
in its own process of a distributed run, where the other processes have just run
through the caches.
"""

from __future__ import annotations

import argparse
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path

AGENT = "miner-0"


def record(episodes: int, path: Path) -> None:
    """Save (run id, [(key, payload)]) of what ``AGENT`` receives in a loopback run."""
    from moomdp.app.launch import run_loopback
    from moomdp.core.config import RunConfig
    from moomdp.runtime.agent_node import AgentNode

    received = []
    for name in ("_on_config", "_on_control", "_on_state"):
        inner = getattr(AgentNode, name)

        def recording(self, key, payload, _inner=inner):
            if self.ident == AGENT:
                received.append((key, payload))
            return _inner(self, key, payload)

        setattr(AgentNode, name, recording)
    config = RunConfig(trials=1, episodes=episodes, eval_every=50, seed=1)
    run_loopback(config)
    path.write_bytes(pickle.dumps((config.run_id, received)))


def replay(path: Path, rounds: int) -> None:
    from moomdp.core import compiled

    why_not = compiled.load_ahead_of_time()
    from moomdp.runtime.agent_node import AgentNode, StateReader
    from moomdp.runtime.bus import LoopbackBus

    run_id, received = pickle.loads(path.read_bytes())
    print(f"{AGENT}'s state handler, {why_not or 'the kernels compiled ahead of time'}")
    for r in range(rounds):
        bus = LoopbackBus()
        node = AgentNode(bus, run_id, AGENT)
        spent, states = 0, 0
        for key, payload in received:
            if not key.endswith("/state"):
                bus.publish(key, payload)
                bus.dispatch(0)
                continue
            StateReader.last = StateReader.last_entries = None  # as in a process of its own
            start = time.perf_counter_ns()
            node._on_state(key, payload)
            spent += time.perf_counter_ns() - start
            states += 1
        print(f"  round {r + 1}: {spent / states / 1e3:.1f} us a state message ({states:,} of them)")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=30)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--replay", type=Path, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.replay:
        replay(args.replay, args.rounds)
        return
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "received.pickle"
        record(args.episodes, path)
        subprocess.run(
            [sys.executable, __file__, "--replay", str(path), "--rounds", str(args.rounds)], check=True
        )


if __name__ == "__main__":
    sys.exit(main())
