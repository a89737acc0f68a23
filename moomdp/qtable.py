"""The rows behind the Q-tables of every trial an agent node runs.

One row per (trial slot, abstract state) ever updated: its key (the κ codes), Q(s, .)
(``UNSEEN`` until an action is first updated), max_a Q(s, a) and pi(s) (-1 while
unset; DOO-Q only). Rows live in growable numpy arrays shared by all the node's
trials, found through an open-addressing hash index, so compiled code reads and
updates them without Python objects. The slot is part of the key: trials never
share a row, and one trial's numbers never depend on another's.
"""

from __future__ import annotations

import numpy as np
from numba import njit

UNSEEN = -1.0
"""Q >= 0 always (rewards are non-negative, Assumption 2): a negative value marks an
entry never updated, which counts as 0."""
EMPTY = -1  # an index cell with no row, a row with no owner, a state with no policy


class QTable:
    """Rows over keys of ``width`` codes with ``n_actions`` values, for ``slots`` trials."""

    def __init__(self, width: int, n_actions: int, slots: int, capacity: int = 1024) -> None:
        if capacity & (capacity - 1):
            raise ValueError("the capacity must be a power of two")
        self.keys = np.zeros((capacity, width), np.int32)
        self.owner = np.full(capacity, EMPTY, np.int32)
        self.q = np.full((capacity, n_actions), UNSEEN)
        self.best = np.zeros(capacity)
        self.policy = np.full(capacity, EMPTY, np.int16)
        self.index = np.full(2 * capacity, EMPTY, np.int64)
        self.used = np.zeros(1, np.int64)  # an array, so compiled code can add rows
        self.entries = np.zeros(slots, np.int64)
        """Per slot, the (state, action) values updated at least once."""

    def reserve(self, n: int) -> None:
        """Room for ``n`` more rows (grows the arrays, keeping the index at most half full)."""
        capacity, need = len(self.owner), int(self.used[0]) + n
        if need <= capacity:
            return
        new = capacity
        while new < need:  # capacities stay powers of two, as the index's mask needs
            new *= 2
        grow = new - capacity
        self.keys = np.concatenate((self.keys, np.zeros((grow, self.keys.shape[1]), np.int32)))
        self.owner = np.concatenate((self.owner, np.full(grow, EMPTY, np.int32)))
        self.q = np.concatenate((self.q, np.full((grow, self.q.shape[1]), UNSEEN)))
        self.best = np.concatenate((self.best, np.zeros(grow)))
        self.policy = np.concatenate((self.policy, np.full(grow, EMPTY, np.int16)))
        self.index = np.full(2 * len(self.owner), EMPTY, np.int64)
        rehash(self.index, self.keys, self.owner, int(self.used[0]))

    def rows_of(self, slot: int) -> np.ndarray:
        """The rows a slot owns, in the order they were added."""
        return np.flatnonzero(self.owner[: int(self.used[0])] == slot)

    def drop(self, slot: int) -> None:
        """Forget a slot's rows. They stay allocated, owned by no one, and their index
        cells stay as tombstones (no key matches a row without an owner) until the
        next growth rehashes the index."""
        self.owner[self.rows_of(slot)] = EMPTY
        self.entries[slot] = 0

    def export(self, slot: int) -> dict:
        """A slot's rows as plain data: key tuple -> (Q(s, .), max, pi)."""
        rows = self.rows_of(slot)
        keys = map(tuple, self.keys[rows].tolist())
        values = zip(self.q[rows].tolist(), self.best[rows].tolist(), self.policy[rows].tolist())
        return {"rows": dict(zip(keys, values)), "entries": int(self.entries[slot])}

    def load(self, slot: int, data: dict) -> None:
        """Replace a slot's rows with an :meth:`export`."""
        self.drop(slot)
        self.reserve(len(data["rows"]))
        for key, (q, best, policy) in data["rows"].items():
            row = add(self.index, self.keys, self.owner, self.used, slot, np.array(key, np.int32))
            self.q[row], self.best[row], self.policy[row] = q, best, policy
        self.entries[slot] = data["entries"]

    def lookup(self, slot: int, key: tuple[int, ...]) -> int:
        """The row of ``key`` in ``slot``, or ``EMPTY``."""
        return find(self.index, self.keys, self.owner, slot, np.array(key, np.int32))

    def memory_bytes(self, slot: int) -> int:
        """Bytes a slot's rows take: key, owner, values, max, policy and two index cells each."""
        per_row = self.keys[0].nbytes + 4 + self.q[0].nbytes + 8 + 2 + 2 * 8
        return len(self.rows_of(slot)) * per_row


@njit(cache=True, inline="always")
def _hash(slot: int, key: np.ndarray) -> np.uint64:
    h = np.uint64(14695981039346656037) ^ np.uint64(slot)
    for code in key:
        h = (h ^ np.uint64(code)) * np.uint64(1099511628211)
    return h ^ (h >> np.uint64(29))


@njit(cache=True, inline="always")
def _is_key(keys: np.ndarray, row: int, key: np.ndarray) -> bool:
    # element by element: a row view keys[row] would cost atomic reference counting
    for j in range(len(key)):
        if keys[row, j] != key[j]:
            return False
    return True


@njit(cache=True, inline="always")
def _probe(index: np.ndarray, keys: np.ndarray, owner: np.ndarray, slot: int, key: np.ndarray) -> int:
    """The index cell of (slot, key): the one holding its row, or the empty one where
    it would go."""
    mask = len(index) - 1
    cell = np.int64(_hash(slot, key) & np.uint64(mask))  # uint64 & int64 would be a float
    for _ in range(len(index)):  # bounded: compiled code cannot be interrupted
        row = index[cell]
        if row == EMPTY:
            return cell
        if owner[row] == slot and _is_key(keys, row, key):
            return cell
        cell = (cell + 1) & mask
    raise RuntimeError("Q-table index full: reserve() must run before rows are added")


@njit(cache=True, inline="always")
def find(index: np.ndarray, keys: np.ndarray, owner: np.ndarray, slot: int, key: np.ndarray) -> int:
    """The row of (slot, key), or ``EMPTY``."""
    return index[_probe(index, keys, owner, slot, key)]


@njit(cache=True, inline="always")
def add(
    index: np.ndarray, keys: np.ndarray, owner: np.ndarray, used: np.ndarray, slot: int, key: np.ndarray
) -> int:
    """The row of (slot, key), a new one if it has none (room must be reserved)."""
    cell = _probe(index, keys, owner, slot, key)
    if index[cell] == EMPTY:
        row = used[0]
        used[0] = row + 1
        keys[row] = key
        owner[row] = slot
        index[cell] = row
    return index[cell]


@njit(cache=True)
def rehash(index: np.ndarray, keys: np.ndarray, owner: np.ndarray, used: int) -> None:
    """Index every owned row of the first ``used`` in an empty ``index``."""
    for row in range(used):
        if owner[row] != EMPTY:
            index[_probe(index, keys, owner, owner[row], keys[row])] = row
