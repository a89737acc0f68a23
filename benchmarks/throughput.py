"""Environment steps per second, loopback and distributed, measured side by side.

    python benchmarks/throughput.py [--trials 4] [--episodes 200] [--repeat 2]

Each configuration runs the same experiment (same seed, same results) on the in-process
loopback bus and as separate processes over a Zenoh router on 127.0.0.1, with one
trial per step message (K = 1) and with every trial batched in one message (K =
trials). The rate counts env steps during the run (startup excluded); the ratio is
distributed / loopback within this one run, which is what stays stable on a shared
machine (absolute figures do not). The best of ``--repeat`` runs is kept.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from moomdp.config import RunConfig
from moomdp.launch import run_loopback, run_processes


def loopback_rate(config: RunConfig) -> float:
    return run_loopback(config).summary()["env_steps_per_second"]


def distributed_rate(config: RunConfig) -> float:
    from moomdp.cli import EXPERIMENT_FLAGS

    args = [a for flag, (name, *_) in EXPERIMENT_FLAGS.items() for a in (flag, str(getattr(config, name)))]
    with tempfile.TemporaryDirectory() as out:
        run_processes(config, Path(out), 60.0, args)
        return json.loads((Path(out) / "summary.json").read_text())["env_steps_per_second"]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--trials", type=int, default=4)
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--repeat", type=int, default=2)
    args = p.parse_args()
    print(f"DOO-Q, {args.trials} trials x {args.episodes} episodes, best of {args.repeat}", file=sys.stderr)
    print(f"{'K':>4} {'loopback steps/s':>17} {'distributed steps/s':>20} {'distributed/loopback':>21}")
    for k in (1, args.trials):
        config = RunConfig(trials=args.trials, episodes=args.episodes, parallel_trials=k)
        loop = max(loopback_rate(config) for _ in range(args.repeat))
        dist = max(distributed_rate(config) for _ in range(args.repeat))
        print(f"{k:>4} {loop:>17,.0f} {dist:>20,.0f} {dist / loop:>21.2f}", flush=True)


if __name__ == "__main__":
    main()
