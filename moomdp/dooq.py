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
from collections.abc import Hashable
from typing import Any

Key = Hashable


class DOOQ:
    """Sparse DOO-Q table holding only the (state, action) entries it has updated.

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
        self.q: dict[tuple[Key, int], float] = {}
        # max_a Q(s, a) and pi(s), kept beside Q: Eq. 1 never lowers a value, so the
        # running maximum is exact and the bootstrap never scans the actions.
        self.vmax: dict[Key, float] = {}
        self.policy: dict[Key, int] = {}

    @property
    def entries(self) -> int:
        """Number of stored (state, action) values."""
        return len(self.q)

    def act(self, key: Key, explore: bool) -> int:
        """Epsilon-greedy when ``explore``, else the greedy action of Eq. 2."""
        rng = self.rng
        if explore and rng.random() < self.epsilon:
            return rng.randrange(self.n_actions)
        action = self.policy.get(key)
        return rng.randrange(self.n_actions) if action is None else action

    def update(self, key: Key, action: int, reward: float, next_key: Key | None) -> None:
        """Eq. 1 and Eq. 2 for one transition; ``next_key`` None means s' is terminal."""
        target = reward if next_key is None else reward + self.gamma * self.vmax.get(next_key, 0.0)
        entry = (key, action)
        self.q[entry] = max(self.q.get(entry, 0.0), target)
        if target > self.vmax.get(key, 0.0):
            self.vmax[key] = target
            self.policy[key] = action

    def snapshot(self) -> dict[str, Any]:
        """Everything needed to resume this learner exactly (plain, picklable data)."""
        return {
            "q": dict(self.q),
            "vmax": dict(self.vmax),
            "policy": dict(self.policy),
            "rng": self.rng.getstate(),
        }

    def restore(self, snap: dict[str, Any]) -> None:
        """Inverse of :meth:`snapshot`."""
        self.q, self.vmax, self.policy = dict(snap["q"]), dict(snap["vmax"]), dict(snap["policy"])
        self.rng.setstate(snap["rng"])
