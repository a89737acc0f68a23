"""Tabular Q-learning with a learning rate, the update of the SAQL and MAQL baselines.

    Q(s, a) <- Q(s, a) + alpha * (r + gamma * max_a' Q(s', a') - Q(s, a))

Epsilon-greedy, greedy ties broken by the seeded generator. Values start at 0 and,
with non-negative rewards, stay non-negative, so a negative value marks an entry the
table has never updated (the entry count counts the others).
"""

from __future__ import annotations

import random
from collections.abc import Hashable

UNSEEN = -1.0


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
        return 0.0 if row is None else max(row[action], 0.0)

    def max_value(self, key: Hashable) -> float:
        row = self.table.get(key)
        return 0.0 if row is None else max(max(row), 0.0)

    def greedy(self, key: Hashable) -> int:
        """An action of maximal value, ties broken at random."""
        row = self.table.get(key)
        if row is None:
            return self.rng.randrange(self.n_actions)
        values = [max(v, 0.0) for v in row]
        best = max(values)
        ties = [a for a, v in enumerate(values) if v == best]
        return ties[0] if len(ties) == 1 else self.rng.choice(ties)

    def act(self, key: Hashable, explore: bool) -> int:
        if explore and self.rng.random() < self.epsilon:
            return self.rng.randrange(self.n_actions)
        return self.greedy(key)

    def update(self, key: Hashable, action: int, reward: float, next_key: Hashable | None) -> None:
        """One Q-learning backup; ``next_key`` None means s' is terminal."""
        target = reward if next_key is None else reward + self.gamma * self.max_value(next_key)
        row = self.table.get(key)
        if row is None:
            row = self.table[key] = [UNSEEN] * self.n_actions
        old = row[action]
        if old < 0:
            self.entries += 1
            old = 0.0
        row[action] = old + self.alpha * (target - old)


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
            return self.rng.randrange(self.q)
        return self.greedy(key) // self.q ** (self.m - 1 - self.own) % self.q
