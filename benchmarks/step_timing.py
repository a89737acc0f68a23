"""Where a one-trial distributed step goes: the time between the handlers of its processes.

    python benchmarks/step_timing.py [--episodes 100] [--spin-ms 2]

Runs ``moomdp run --trials 1`` (Goldmine DOO-Q, every component in its own process)
with a clock read at each step's milestones in every process: the env server's state
published, each agent's handler entered and its answer published, each answer's
handler entered at the env server. CLOCK_MONOTONIC is one clock for the whole machine,
so the differences between processes are times on the way. Prints the medians over
the middle 60% of the steps, and then the floor that the run's own work sets: the
fan-out with the env server's part and an agent's handler's CPU spun into it, beside a
bare one (the marks add a few µs to each). The components are the installed ones;
``step_marks/``'s ``sitecustomize`` module, put on the processes' path for the run,
wraps the handlers as their modules load.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np
from bench import round_trip_floor

from moomdp.app.launch import run_processes
from moomdp.core.config import RunConfig

MARKS = Path(__file__).resolve().parent / "step_marks"
"""The directory of the ``sitecustomize`` module that wraps the handlers."""


def milestones(stamps: Path) -> dict[str, list[tuple]]:
    """Per process (its component id), its marks in order: (mark, agent, wall ns, CPU ns)."""
    return {f.stem.rsplit("-", 1)[0]: np.load(f, allow_pickle=True).tolist() for f in stamps.glob("*.npy")}


def spans(marks: list[tuple], start: str, end: str, clock: int) -> list[int]:
    """The ns from each ``start`` mark to the ``end`` mark after it, on ``clock`` (2: the
    wall, 3: the thread's CPU)."""
    out, since = [], None
    for mark, _, *times in marks:
        if mark == start:
            since = times[clock - 2]
        elif mark == end and since is not None:
            out.append(times[clock - 2] - since)
            since = None
    return out


def middle(values: list[int]) -> float:
    """The median of the middle 60%, in us (nan for none: a mark the components do not have)."""
    if not values:
        return float("nan")
    return statistics.median(values[int(len(values) * 0.2) : int(len(values) * 0.8)]) / 1e3


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--spin-ms", default="2")
    args = p.parse_args()
    config = RunConfig(trials=1, episodes=args.episodes, eval_every=50, seed=1)
    fan_out = round_trip_floor(2000, echoes=3)[0] * 1e6
    with tempfile.TemporaryDirectory() as stamps:
        os.environ["PYTHONPATH"] = os.pathsep.join(filter(None, (str(MARKS), os.environ.get("PYTHONPATH"))))
        os.environ["MOOMDP_STAMPS"] = stamps
        with tempfile.TemporaryDirectory() as out:
            run_processes(config, Path(out), 60.0, bus_flags=["--spin-ms", args.spin_ms])
        marks = milestones(Path(stamps))
    env = marks.pop("env-server")
    published = [wall for mark, _, wall, _ in env if mark == "state"]
    answers = [(who, wall) for mark, who, wall, _ in env if mark == "answer"]
    agents = sorted(marks)
    ticks = min(len(published) - 1, *(sum(m[0] == "received" for m in marks[a]) for a in agents))
    walls: dict[str, list[int]] = {}
    for a in agents:
        received = [wall for mark, _, wall, _ in marks[a] if mark == "received"]
        sent = [wall for mark, _, wall, _ in marks[a] if mark == "published"]
        back = [wall for who, wall in answers if who == a]
        for k in range(ticks):
            walls.setdefault(f"state to {a}'s handler", []).append(received[k] - published[k])
            walls.setdefault(f"{a}'s handler", []).append(sent[k] - received[k])
            walls.setdefault(f"{a}'s answer to the env server's handler", []).append(back[k] - sent[k])
    last = [max(wall for _, wall in answers[k * len(agents) : (k + 1) * len(agents)]) for k in range(ticks)]
    walls["the last answer's handler to the next state published"] = [
        published[k + 1] - last[k] for k in range(ticks)
    ]
    walls["whole step (state to next state)"] = [published[k + 1] - published[k] for k in range(ticks)]
    print(f"one trial, distributed, {ticks:,} steps (medians of the middle 60%), --spin-ms {args.spin_ms}")
    print("  wall time")
    for part, values in walls.items():
        print(f"    {part:<55} {middle(values):8.1f} us")
    steps = np.array(walls["whole step (state to next state)"]) / 1e3
    slow = steps > 4 * np.median(steps)
    share, typical = steps[slow].sum() / steps.sum(), np.median(steps[slow])
    print(
        f"  the mean step {steps.mean():.1f} us; {slow.sum():,} steps over 4x the median take"
        f" {share:.0%} of the time (median of those: {typical:,.0f} us)"
    )
    print(
        f"  the bare fan-out to three processes and back, just before: {fan_out:.1f} us; the step's median"
        f" {middle(walls['whole step (state to next state)']) / fan_out:.2f} x that, its mean"
        f" {steps.mean() / fan_out:.2f} x"
    )
    print(f"  {agents[0]}'s handler, its thread's CPU time by part")
    for part, start, end in (
        ("up to the compiled call", "received", "learn"),
        ("read, κ, learn and act (the compiled call)", "learn", "learned"),
        ("encode the answer", "learned", "put"),
        ("publish it (Zenoh put)", "put", "put-done"),
        ("the whole handler", "received", "published"),
    ):
        print(f"    {part:<55} {middle(spans(marks[agents[0]], start, end, 3)):8.1f} us")
    # the floor this run's own work sets: the fan-out with that work spun into it, beside a bare one
    env_part = middle(walls["the last answer's handler to the next state published"])
    agent_part = middle(spans(marks[agents[0]], "received", "published", 3))
    bare = round_trip_floor(2000, echoes=3)[0] * 1e6
    floor = round_trip_floor(2000, echoes=3, work=(env_part / 1e6, agent_part / 1e6))[0] * 1e6
    print(
        f"  the fan-out with this run's work spun into it (the env server's {env_part:.0f} us, each agent's"
        f" {agent_part:.0f} us): {floor:.1f} us, {floor / bare:.2f} x a bare one beside it ({bare:.1f} us)"
    )


if __name__ == "__main__":
    sys.exit(main())
