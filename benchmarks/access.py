"""What the access control of ``moomdp run`` costs: distributed DOO-Q with and without
it, side by side.

    python benchmarks/access.py [--rounds 3]

Each round runs K = 1 and K = 70 (trials per message) once each way, alternating, and
the table gives the medians of env steps per second and of the per-round ratio
secured / open. With access control the router checks every message against the
ACL; the login happens once, at the start, which the rates leave out.
"""

from __future__ import annotations

import argparse
import statistics

from bench import distributed

from moomdp.core.config import RunConfig

CONFIGS = {1: RunConfig(trials=1, episodes=100), 70: RunConfig(trials=70, episodes=20)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rounds", type=int, default=3, help="rounds (default: %(default)s)")
    args = p.parse_args()
    if args.rounds < 1:
        p.error("--rounds must be at least 1")
    runs: dict[int, list[tuple[float, float]]] = {k: [] for k in CONFIGS}
    for _ in range(args.rounds):
        for k, config in CONFIGS.items():
            open_rate = distributed(config, secure=False)["env_steps_per_second"]
            secured = distributed(config, secure=True)["env_steps_per_second"]
            runs[k].append((open_rate, secured))
    print(f"env steps/s, distributed, medians of {args.rounds} rounds")
    print("   K          open     secured   secured/open (per round)")
    for k, pairs in runs.items():
        each = ", ".join(f"{s / o:.2f}" for o, s in pairs)
        ratio = statistics.median(s / o for o, s in pairs)
        o, s = statistics.median(o for o, _ in pairs), statistics.median(s for _, s in pairs)
        print(f"   {k:<3} {o:>11,.0f} {s:>11,.0f}   {ratio:>6.2f} ({each})")


if __name__ == "__main__":
    main()
