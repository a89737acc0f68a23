"""Where a one-trial distributed step goes: the time between the handlers of its processes.

    python benchmarks/step_timing.py [--episodes 100] [--spin-ms 2]

Runs ``moomdp run --trials 1`` (Goldmine DOO-Q, every component in its own process)
with a clock read at each step's milestones in every process: the env server's state
published, each agent's handler entered and its answer published, each answer's
handler entered at the env server. CLOCK_MONOTONIC is one clock for the whole machine,
so the differences between processes are times on the way. Prints the medians over
the middle 60% of the steps. The components are the installed ones; ``step_marks/``'s
``sitecustomize`` module, put on the processes' path for the run, wraps the handlers as
their modules load.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np

from moomdp.app.launch import run_processes
from moomdp.core.config import RunConfig

MARKS = Path(__file__).resolve().parent / "step_marks"
"""The directory of the ``sitecustomize`` module that wraps the handlers."""


def milestones(stamps: Path) -> dict[str, list[tuple[str, int]]]:
    """Per process (its component id), its marks in order: (mark, who, ns)."""
    return {f.stem.rsplit("-", 1)[0]: np.load(f, allow_pickle=True).tolist() for f in stamps.glob("*.npy")}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--spin-ms", default="2")
    args = p.parse_args()
    config = RunConfig(trials=1, episodes=args.episodes, eval_every=50, seed=1)
    with tempfile.TemporaryDirectory() as stamps:
        os.environ["PYTHONPATH"] = os.pathsep.join(filter(None, (str(MARKS), os.environ.get("PYTHONPATH"))))
        os.environ["MOOMDP_STAMPS"] = stamps
        with tempfile.TemporaryDirectory() as out:
            run_processes(config, Path(out), 60.0, bus_flags=["--spin-ms", args.spin_ms])
        marks = milestones(Path(stamps))
    env = marks.pop("env-server")
    published = [t for mark, _, t in env if mark == "state"]
    answers = [(who, t) for mark, who, t in env if mark == "answer"]
    agents = sorted(a for a in marks if a.startswith("miner"))
    ticks = min(len(published) - 1, *(sum(m == "received" for m, _, _ in marks[a]) for a in agents))
    parts: dict[str, list[float]] = {}
    for a in agents:
        received = [t for m, _, t in marks[a] if m == "received"]
        sent = [t for m, _, t in marks[a] if m == "published"]
        back = [t for who, t in answers if who == a]
        for k in range(ticks):
            parts.setdefault(f"state to {a}'s handler", []).append(received[k] - published[k])
            parts.setdefault(f"{a}'s handler", []).append(sent[k] - received[k])
            parts.setdefault(f"{a}'s answer to the env server's handler", []).append(back[k] - sent[k])
    last = [max(t for who, t in answers[k * len(agents) : (k + 1) * len(agents)]) for k in range(ticks)]
    parts["the last answer's handler to the next state published"] = [
        published[k + 1] - last[k] for k in range(ticks)
    ]
    parts["whole step (state to next state)"] = [published[k + 1] - published[k] for k in range(ticks)]
    lo, hi = int(ticks * 0.2), int(ticks * 0.8)
    print(f"one trial, distributed, {ticks:,} steps (the middle {hi - lo:,}), --spin-ms {args.spin_ms}")
    for part, values in parts.items():
        middle = values[lo:hi]
        print(f"  {part:<55} {statistics.median(middle) / 1e3:8.1f} us")


if __name__ == "__main__":
    sys.exit(main())
