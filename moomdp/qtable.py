"""The rows behind the Q-tables of every trial an agent node runs.

One row per (trial slot, abstract state) ever updated: its key (the κ codes), Q(s, .)
(``UNSEEN`` until an action is first updated), max_a Q(s, a) and pi(s) (-1 while
unset; DOO-Q only). Rows live in growable numpy arrays shared by all the node's
trials, found through an open-addressing hash index, so compiled code reads and
updates them without Python objects. The slot is part of the key: trials never
share a row, and one trial's numbers never depend on another's. A finished trial's
rows are cleared and reused by the trials that follow it, so a node's memory follows
the trials in flight, not all the trials it has run.
"""

from __future__ import annotations

import numpy as np
from numba import njit

UNSEEN = -1.0
"""Q >= 0 always (rewards are non-negative, Assumption 2): a negative value marks an
entry never updated, which counts as 0."""
EMPTY = -1  # an index cell with no row, a row with no owner, a state with no policy
ROWS, FREE, CELLS = 0, 1, 2
"""What ``QTable.counts`` holds: rows ever allocated, dropped rows waiting to be
reused, and index cells taken (rows indexed, plus the tombstones of dropped ones)."""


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
        self.counts = np.zeros(3, np.int64)  # an array, so compiled code can add rows
        self.free = np.zeros(capacity, np.int64)  # the dropped rows, reused first
        self.entries = np.zeros(slots, np.int64)
        """Per slot, the (state, action) values updated at least once."""

    def reserve(self, n: int) -> None:
        """Room for ``n`` more rows: grows the arrays if the free rows do not suffice,
        and rebuilds the index (dropping tombstones) to keep it at most half full."""
        rows, free, cells = (int(c) for c in self.counts)
        capacity, need = len(self.owner), rows + max(0, n - free)
        if need > capacity:
            new = capacity
            while new < need:  # capacities stay powers of two, as the index's mask needs
                new *= 2
            grow = new - capacity
            self.keys = np.concatenate((self.keys, np.zeros((grow, self.keys.shape[1]), np.int32)))
            self.owner = np.concatenate((self.owner, np.full(grow, EMPTY, np.int32)))
            self.q = np.concatenate((self.q, np.full((grow, self.q.shape[1]), UNSEEN)))
            self.best = np.concatenate((self.best, np.zeros(grow)))
            self.policy = np.concatenate((self.policy, np.full(grow, EMPTY, np.int16)))
            self.free = np.concatenate((self.free, np.zeros(grow, np.int64)))
        elif cells + n <= capacity:
            return
        self.index = np.full(2 * len(self.owner), EMPTY, np.int64)
        self.counts[CELLS] = rehash(self.index, self.keys, self.owner, rows)

    def rows_of(self, slot: int) -> np.ndarray:
        """The rows a slot owns, in row order."""
        return np.flatnonzero(self.owner[: int(self.counts[ROWS])] == slot)

    def drop(self, slot: int) -> None:
        """Forget a slot's rows: they go, cleared, to the free list that :func:`add`
        takes from, and their index cells stay as tombstones (no key matches a row of
        another owner) until :meth:`reserve` rebuilds the index."""
        rows = self.rows_of(slot)
        self.owner[rows] = EMPTY
        self.q[rows], self.best[rows], self.policy[rows] = UNSEEN, 0.0, EMPTY
        free = int(self.counts[FREE])
        self.free[free : free + len(rows)] = rows
        self.counts[FREE] += len(rows)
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
            row = add(
                self.index, self.keys, self.owner, self.counts, self.free, slot, np.array(key, np.int32)
            )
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
    # element by element, not the row view keys[row] (see the note above agent.kappa)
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
    index: np.ndarray,
    keys: np.ndarray,
    owner: np.ndarray,
    counts: np.ndarray,
    free: np.ndarray,
    slot: int,
    key: np.ndarray,
) -> int:
    """The row of (slot, key), a new one if it has none: a dropped row if any, else
    the next unused one (room must be reserved)."""
    cell = _probe(index, keys, owner, slot, key)
    if index[cell] == EMPTY:
        if counts[FREE]:
            counts[FREE] -= 1
            row = free[counts[FREE]]
        else:
            row = counts[ROWS]
            counts[ROWS] = row + 1
        for j in range(len(key)):
            keys[row, j] = key[j]
        owner[row] = slot
        index[cell] = row
        counts[CELLS] += 1
    return index[cell]


@njit(cache=True)
def rehash(index: np.ndarray, keys: np.ndarray, owner: np.ndarray, rows: int) -> int:
    """Index every owned row of the first ``rows`` in an empty ``index``; return how many."""
    cells = 0
    for row in range(rows):
        if owner[row] != EMPTY:
            index[_probe(index, keys, owner, owner[row], keys[row])] = row
            cells += 1
    return cells
