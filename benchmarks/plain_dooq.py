"""The yardstick for one trial's speed: DOO-Q on Goldmine as a user would write it
without the runtime, in plain Python (tuple-keyed dicts, no numba, no bus).

    python benchmarks/plain_dooq.py [--episodes 2000] [--seed 1]

The paper's map (5×5, 4 inner walls, 3 miners, 6 gold, 5 actions), Eq. 10's reward,
episodes from the trial's base state with Sattolo-permuted positions, DOO-Q's
optimistic update and policy cache, ε = 0.1, γ = 0.9, learning episodes only. Prints
env steps/s; ``benchmarks/bench.py`` runs it beside a one-trial ``moomdp run``.
"""

from __future__ import annotations

import argparse
import random
import time

SIDE, MINERS, GOLD, GAMMA, EPSILON = 5, 3, 6, 0.9, 0.1
MOVES = ((0, 1), (0, -1), (1, 0), (-1, 0))  # north, south, east, west; action 4 takes gold
INNER = ((1, 1, 1), (1, 3, 0), (2, 3, 0), (3, 1, 0))  # (x, y, move) of the paper's walls


def blocked_edges() -> set[tuple[int, int, int]]:
    """(x, y, move) for every move a wall stops: the border and both sides of each inner wall."""
    edges = {(x, y, m) for x in range(SIDE) for y in range(SIDE) for m, (dx, dy) in enumerate(MOVES)
             if not (0 <= x + dx < SIDE and 0 <= y + dy < SIDE)}  # fmt: skip
    for x, y, m in INNER:
        dx, dy = MOVES[m]
        edges |= {(x, y, m), (x + dx, y + dy, m ^ 1)}  # m ^ 1: the opposite move
    return edges


def run(episodes: int, seed: int) -> tuple[int, float]:
    """Env steps and seconds of ``episodes`` learning episodes of one trial."""
    rng, walls = random.Random(seed), blocked_edges()
    base = [(rng.randrange(SIDE), rng.randrange(SIDE)) for _ in range(MINERS + GOLD)]
    q = [{} for _ in range(MINERS)]  # per miner: kappa -> [Q(kappa, a) for a in 0..4]
    policy = [{} for _ in range(MINERS)]  # per miner: kappa -> the cached action
    steps, start = 0, time.perf_counter()
    for _ in range(episodes):
        miners, gold = base[:MINERS], base[MINERS:]
        for objs in (miners, gold):  # Sattolo's shuffle: a uniform cyclic permutation
            for i in range(len(objs) - 1, 0, -1):
                j = rng.randrange(i)
                objs[i], objs[j] = objs[j], objs[i]
        gold = list(gold)
        while True:
            kappas = [(miners[i], tuple(sorted(miners[:i] + miners[i + 1 :])), tuple(sorted(gold)))
                      for i in range(MINERS)]  # fmt: skip
            actions = []
            for i, kappa in enumerate(kappas):
                row = q[i].get(kappa)
                if rng.random() < EPSILON or row is None:
                    actions.append(rng.randrange(5))
                elif kappa in policy[i]:
                    actions.append(policy[i][kappa])
                else:  # greedy, ties broken at random
                    best = max(row)
                    actions.append(rng.choice([a for a in range(5) if row[a] == best]))
            collected = hits = 0
            for i, a in enumerate(actions):
                x, y = miners[i]
                if a < 4:
                    if (x, y, a) in walls:
                        hits += 1
                    else:
                        miners[i] = (x + MOVES[a][0], y + MOVES[a][1])
                elif miners[i] in gold:
                    gold[gold.index(miners[i])] = (-1, -1)
                    collected += 1
            pairs = sum(miners[i] == miners[j] for i in range(MINERS) for j in range(i + 1, MINERS))
            reward = 100.0 * collected * GAMMA ** (2 * pairs + 1.5 * hits) if collected else 0.0
            done = all(g == (-1, -1) for g in gold)
            steps += 1
            for i in range(MINERS):
                kappa, a = kappas[i], actions[i]
                row = q[i].setdefault(kappa, [0.0] * 5)
                following = [0.0] if done else q[i].get(
                    (miners[i], tuple(sorted(miners[:i] + miners[i + 1 :])), tuple(sorted(gold))), [0.0]
                )  # fmt: skip
                target = reward + GAMMA * max(following)
                if target > row[a]:
                    if max(row) < target:
                        policy[i][kappa] = a  # the cache follows a new strict maximum
                    row[a] = target
            if done:
                break
    return steps, time.perf_counter() - start


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=2000)
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args()
    steps, seconds = run(args.episodes, args.seed)
    print(f"{steps} env steps in {seconds:.2f} s: {steps / seconds:.0f} steps/s")


if __name__ == "__main__":
    main()
