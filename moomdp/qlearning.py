"""Tabular Q-learning with a learning rate, the update of the SAQL and MAQL baselines.

    Q(s, a) <- Q(s, a) + alpha * (r + gamma * max_a' Q(s', a') - Q(s, a))

Epsilon-greedy, greedy ties broken by the seeded generator. A state's row holds only
the actions it has updated (a value never updated is 0), so a MAQL row of 125 joint
actions costs what its two or three visited ones do. Rewards are non-negative, so
every value stays >= 0 and the maximum of a row is that of its stored values, or 0.
"""

from __future__ import annotations

import random
from collections.abc import Hashable

from moomdp.seeding import below


class QLearning:
    """A sparse table: per visited state, the values of the actions updated there."""

    def __init__(
        self, n_actions: int, rng: random.Random, alpha: float = 0.2, gamma: float = 0.9, epsilon: float = 0.1
    ) -> None:
        self.n_actions = n_actions
        self.rng = rng
        self.alpha = alpha
        self.gamma = gamma
        self.epsilon = epsilon
        self.table: dict[Hashable, dict[int, float]] = {}
        self.entries = 0

    def value(self, key: Hashable, action: int) -> float:
        return self.table.get(key, {}).get(action, 0.0)

    def max_value(self, key: Hashable) -> float:
        row = self.table.get(key)
        return max(row.values()) if row else 0.0

    def greedy(self, key: Hashable) -> int:
        """An action of maximal value, ties broken at random among them in action order."""
        row = self.table.get(key)
        best = max(row.values()) if row else 0.0
        if best > 0.0:
            ties = sorted(a for a, v in row.items() if v == best)
        else:  # every action not stored is at 0 too
            ties = [a for a in range(self.n_actions) if not row or row.get(a, 0.0) == 0.0]
        return ties[0] if len(ties) == 1 else ties[below(self.rng, len(ties))]

    def act(self, key: Hashable, explore: bool) -> int:
        if explore and self.rng.random() < self.epsilon:
            return below(self.rng, self.n_actions)
        return self.greedy(key)

    def update(self, key: Hashable, action: int, reward: float, next_key: Hashable | None) -> None:
        """One Q-learning backup; ``next_key`` None means s' is terminal."""
        target = reward if next_key is None else reward + self.gamma * self.max_value(next_key)
        row = self.table.get(key)
        if row is None:
            row = self.table[key] = {}
        old = row.get(action)
        if old is None:
            self.entries += 1
            old = 0.0
        row[action] = old + self.alpha * (target - old)

    def snapshot(self) -> dict:
        """Everything needed to resume this learner exactly."""
        return {
            "table": {s: dict(row) for s, row in self.table.items()},
            "entries": self.entries,
            "rng": self.rng.getstate(),
        }

    def restore(self, snap: dict) -> None:
        self.table = {s: dict(row) for s, row in snap["table"].items()}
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
