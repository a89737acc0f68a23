"""Tabular Q-learning with a learning rate, the update of the SAQL and MAQL baselines.

    Q(s, a) <- Q(s, a) + alpha * (r + gamma * max_a' Q(s', a') - Q(s, a))

Epsilon-greedy, greedy ties broken by the seeded generator. A state's row starts
with every value at UNSEEN, a -0.0 that equals 0.0 in every comparison and sum, so
the arithmetic is Q-learning's from 0; only its identity tells an entry the table has
never updated, which is what the entry count counts.
"""

from __future__ import annotations

import math
import random
from collections.abc import Hashable

from moomdp.seeding import below

UNSEEN = -0.0


class QLearning:
    """A sparse table: a row of ``n_actions`` values per visited state."""

    def __init__(
        self, n_actions: int, rng: random.Random, alpha: float = 0.2, gamma: float = 0.9, epsilon: float = 0.1
    ) -> None:
        self.n_actions = n_actions
        self.rng = rng
        self.alpha = alpha
        self.gamma = gamma
        self.epsilon = epsilon
        self.table: dict[Hashable, list[float]] = {}
        self.entries = 0

    def value(self, key: Hashable, action: int) -> float:
        row = self.table.get(key)
        return 0.0 if row is None else row[action]

    def max_value(self, key: Hashable) -> float:
        row = self.table.get(key)
        return 0.0 if row is None else max(row)

    def greedy(self, key: Hashable) -> int:
        """An action of maximal value, ties broken at random."""
        row = self.table.get(key)
        if row is None:
            return below(self.rng, self.n_actions)
        best = max(row)
        if row.count(best) == 1:
            return row.index(best)
        ties = [a for a, v in enumerate(row) if v == best]
        return ties[below(self.rng, len(ties))]

    def act(self, key: Hashable, explore: bool) -> int:
        if explore and self.rng.random() < self.epsilon:
            return below(self.rng, self.n_actions)
        return self.greedy(key)

    def update(self, key: Hashable, action: int, reward: float, next_key: Hashable | None) -> None:
        """One Q-learning backup; ``next_key`` None means s' is terminal."""
        target = reward if next_key is None else reward + self.gamma * self.max_value(next_key)
        row = self.table.get(key)
        if row is None:
            row = self.table[key] = [UNSEEN] * self.n_actions
        old = row[action]
        if old is UNSEEN:
            self.entries += 1
        row[action] = old + self.alpha * (target - old)

    def snapshot(self) -> dict:
        """Everything needed to resume this learner exactly."""
        return {
            "table": {s: list(row) for s, row in self.table.items()},
            "entries": self.entries,
            "rng": self.rng.getstate(),
        }

    def restore(self, snap: dict) -> None:
        # Pickling keeps -0.0 but not its identity: make never-updated entries UNSEEN
        # again (an update never yields -0.0: -0.0 + x * 0.0 is +0.0).
        self.table = {
            s: [UNSEEN if v == 0 and math.copysign(1.0, v) < 0 else v for v in row]
            for s, row in snap["table"].items()
        }
        self.entries = snap["entries"]
        self.rng.setstate(snap["rng"])


class JointActionQLearning(QLearning):
    """MAQL's learner for miner ``own`` of ``m``: Q over joint actions (index
    ``sum(a_i * q ** (m - 1 - i))``), acting on its part of the greedy joint action."""

    def __init__(self, q: int, m: int, own: int, rng: random.Random, **kw: float) -> None:
        super().__init__(q**m, rng, **kw)
        self.q, self.m, self.own = q, m, own

    def joint_index(self, actions: tuple[int, ...]) -> int:
        index = 0
        for a in actions:
            index = index * self.q + a
        return index

    def act(self, key: Hashable, explore: bool) -> int:
        if explore and self.rng.random() < self.epsilon:
            return below(self.rng, self.q)
        return self.greedy(key) // self.q ** (self.m - 1 - self.own) % self.q
