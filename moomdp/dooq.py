"""DOO-Q (Algorithm 1): one agent's local learner over abstract states and own actions.

The table starts at 0 (rewards are non-negative, Assumption 2) and only grows:
    Eq. 1   Q(s, a) <- max{Q(s, a), r + gamma * max_a' Q(s', a')}   (no learning rate)
    Eq. 2   pi(s) <- a only when that update raised max_a Q(s, a)
Greedy action: pi(s) where set, else a seeded random tie-break (an unset pi(s) means
every action of s is still at 0, so all of them tie). Exploration is epsilon-greedy.
The agent never sees the others' actions; pi is what coordinates them.

Used as-is by DQL too: the learners differ only in the key they are given (κ with
abstracted classes for DOO-Q, the full concrete state for DQL).
"""

from __future__ import annotations

import random
import sys
from collections.abc import Hashable
from typing import Any

from moomdp.seeding import below

Key = Hashable


UNSEEN = -1.0  # Q >= 0 always (Assumption 2): a negative value marks an entry never updated


class DOOQ:
    """Sparse DOO-Q table: a row per visited state, counting the entries updated.

    Args:
        n_actions: the agent's own actions are ``range(n_actions)``.
        rng: this agent's generator for this trial (exploration and tie-breaks).
        gamma: discount factor.
        epsilon: exploration rate of :meth:`act` when exploring.
    """

    def __init__(self, n_actions: int, rng: random.Random, gamma: float = 0.9, epsilon: float = 0.1) -> None:
        self.n_actions = n_actions
        self.rng = rng
        self.gamma = gamma
        self.epsilon = epsilon
        # s -> [Q(s, a) for each a] + [max_a Q(s, a)]. Eq. 1 never lowers a value, so
        # the running maximum is exact and the bootstrap never scans the actions.
        self.table: dict[Key, list[float]] = {}
        self.policy: dict[Key, int] = {}
        self.entries = 0
        """Number of stored (state, action) values."""

    def act(self, key: Key, explore: bool) -> int:
        """Epsilon-greedy when ``explore``, else the greedy action of Eq. 2."""
        rng = self.rng
        if explore and rng.random() < self.epsilon:
            return below(rng, self.n_actions)
        action = self.policy.get(key)
        return below(rng, self.n_actions) if action is None else action

    def update(self, key: Key, action: int, reward: float, next_key: Key | None) -> None:
        """Eq. 1 and Eq. 2 for one transition; ``next_key`` None means s' is terminal."""
        target = reward
        if next_key is not None:
            following = self.table.get(next_key)
            if following is not None:
                target += self.gamma * following[-1]
        row = self.table.get(key)
        if row is None:
            row = self.table[key] = [UNSEEN] * self.n_actions + [0.0]
        if row[action] < 0:
            self.entries += 1
            row[action] = max(0.0, target)
        elif target > row[action]:
            row[action] = target
        if target > row[-1]:
            row[-1] = target
            self.policy[key] = action

    def values(self) -> dict[tuple[Key, int], float]:
        """Every stored Q(s, a), for inspection."""
        return {(s, a): v for s, row in self.table.items() for a, v in enumerate(row[:-1]) if v >= 0}

    def max_value(self, key: Key) -> float:
        """max_a Q(s, a) (0 for a state never updated)."""
        row = self.table.get(key)
        return 0.0 if row is None else row[-1]

    def memory_bytes(self) -> int:
        """Approximate bytes the table holds: dicts, keys, rows and stored values."""
        size = sys.getsizeof(self.table) + sys.getsizeof(self.policy)
        for key, row in self.table.items():
            size += sys.getsizeof(key) + sys.getsizeof(row)
            size += sum(sys.getsizeof(v) for v in row if v is not UNSEEN)
        return size

    def snapshot(self) -> dict[str, Any]:
        """Everything needed to resume this learner exactly (plain, picklable data)."""
        return {
            "table": {s: list(row) for s, row in self.table.items()},
            "policy": dict(self.policy),
            "entries": self.entries,
            "rng": self.rng.getstate(),
        }

    def restore(self, snap: dict[str, Any]) -> None:
        """Inverse of :meth:`snapshot`."""
        self.table = {s: list(row) for s, row in snap["table"].items()}
        self.policy = dict(snap["policy"])
        self.entries = snap["entries"]
        self.rng.setstate(snap["rng"])
