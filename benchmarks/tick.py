"""Where a one-trial loopback tick goes: time per env step by part.

    python benchmarks/tick.py [--episodes 200]

Runs ``moomdp run --loopback --trials 1`` in this process with a timer around each
handler and the calls inside it, and prints each part's own time (its children's
taken out) per env step, beside the plain-Python DOO-Q of ``plain_dooq.py`` measured in
the same minute. The timers add about a microsecond per call; "the rest" is what no
timer covers: the bus's queue, the orchestrator and the loop.
"""

from __future__ import annotations

import argparse
import time
from collections import Counter

import plain_dooq

from moomdp.app.launch import run_loopback
from moomdp.core.config import RunConfig
from moomdp.learners import agent
from moomdp.runtime import agent_node, env_server

AGENT, ARGUMENTS, KERNEL = (
    "agent: decode, check, encode, publish",
    "agent: the compiled call's arguments",
    "agent: the compiled call",
)
ANSWER, STEP, STATE = (
    "env: decode and check an answer",
    "env: the joint action and the step",
    "env: the state message",
)
PARTS = (  # (owner, attribute, part, the part it is called in)
    (agent_node.AgentNode, "_on_state", AGENT, None),
    (agent.LearningAgent, "observe", ARGUMENTS, AGENT),
    (agent, "observe_entries", KERNEL, ARGUMENTS),
    (env_server.EnvServer, "_on_action", ANSWER, None),
    (env_server.EnvServer, "_advance", STEP, ANSWER),
    (env_server.EnvServer, "_publish_tick", STATE, STEP),
)


def timed(totals: Counter, calls: Counter) -> None:
    """Wrap every part's function so that its inclusive time adds to ``totals``."""
    for owner, name, part, _ in PARTS:
        inner = getattr(owner, name)

        def wrapper(*args, _inner=inner, _part=part):
            start = time.perf_counter_ns()
            try:
                return _inner(*args)
            finally:
                totals[_part] += time.perf_counter_ns() - start
                calls[_part] += 1

        setattr(owner, name, wrapper)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=200)
    args = p.parse_args()
    config = RunConfig(trials=1, episodes=args.episodes, eval_every=50, seed=1)
    totals, calls = Counter(), Counter()
    timed(totals, calls)
    run_loopback(config)  # compiles, or loads, the kernels
    totals.clear()
    calls.clear()
    start = time.perf_counter()
    steps = run_loopback(config).summary()["env_steps"]
    wall = time.perf_counter() - start
    plain_steps, plain_seconds = plain_dooq.run(args.episodes, seed=1)
    own = dict(totals)
    for _, _, part, parent in PARTS:
        if parent:
            own[parent] -= totals[part]
    print(f"one trial, loopback: {steps:,} env steps, {1e6 * wall / steps:.1f} us each")
    print(f"{'part':<46}{'us/step':>8}{'calls/step':>12}")
    for _, _, part, _ in PARTS:
        print(f"{part:<46}{own[part] / 1e3 / steps:>8.1f}{calls[part] / steps:>12.1f}")
    rest = 1e9 * wall - sum(totals[part] for _, _, part, parent in PARTS if not parent)
    print(f"{'the rest':<46}{rest / 1e3 / steps:>8.1f}")
    print(f"the plain script: {1e6 * plain_seconds / plain_steps:.1f} us a step")


if __name__ == "__main__":
    main()
