"""The rows behind the Q-tables of every trial an agent node runs.

One row per (trial slot, abstract state) ever updated: its key (the κ codes), Q(s, .)
(``UNSEEN`` until an action is first updated), max_a Q(s, a) and pi(s) (-1 while
unset; DOO-Q only). Rows live in growable numpy arrays shared by all the node's
trials, found through an open-addressing hash index, so compiled code reads and
updates them without Python objects. The slot is part of the key: trials never
share a row, and one trial's numbers never depend on another's. A finished trial's
rows are cleared and reused by the trials that follow it, so a node's memory follows
the trials in flight, not all the trials it has run.

A sparse table (MAQL's, over 125 joint actions of which a state sees a handful) keeps
no dense Q(s, .): each row heads a chain of the (action, value) entries updated, in
action order, drawn from a pool that dropped rows give back to. The rules read both
layouts with the same arithmetic, so they give the same numbers.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from moomdp.core.compiled import INT, VOID, Group, array, kernel

UNSEEN = -1.0
"""Q >= 0 always (rewards are non-negative, Assumption 2): a negative value marks an
entry never updated, which counts as 0."""
EMPTY = -1  # an index cell with no row, a row with no owner, a state with no policy
ROWS, FREE, CELLS, ENTRIES, FREE_ENTRIES = range(5)
"""What ``QTable.counts`` holds: rows ever allocated, dropped rows waiting to be
reused, index cells taken (rows indexed, plus the tombstones of dropped ones), and a
sparse table's pool entries ever allocated and freed ones waiting to be reused."""
ACTION, NEXT = 0, 1
"""The columns of a sparse table's ``links``: an entry's action and the next entry of
its row's chain."""


class Arrays(NamedTuple):
    """A :class:`QTable`'s arrays, as the compiled rules take them (see its fields)."""

    keys: np.ndarray
    owner: np.ndarray
    q: np.ndarray
    best: np.ndarray
    policy: np.ndarray
    index: np.ndarray
    counts: np.ndarray
    free: np.ndarray
    entries: np.ndarray
    head: np.ndarray
    links: np.ndarray
    values: np.ndarray
    free_entries: np.ndarray


ARRAYS = Arrays(
    keys=array("i2", 2), owner=array("i4"), q=array("f8", 2), best=array("f8"), policy=array("i2"),
    index=array("i4"), counts=array("i8"), free=array("i4"), entries=array("i8"), head=array("i4"),
    links=array("i4", 2), values=array("f8"), free_entries=array("i4"),
)  # fmt: skip
"""The type of each of a QTable's arrays, for the kernels compiled ahead of time."""
TABLE = Group(tuple(ARRAYS))
"""A QTable's :class:`Arrays` as one argument of an exported kernel."""
_KEY = array("i4")  # a key of κ codes, as the kernels build it


class QTable:
    """Rows over keys of ``width`` codes with ``n_actions`` values, for ``slots`` trials;
    ``sparse``: the values in chains of entries instead of dense rows."""

    def __init__(
        self, width: int, n_actions: int, slots: int, capacity: int = 1024, sparse: bool = False
    ) -> None:
        self.n_actions, self.sparse = n_actions, sparse
        # codes fit 16 bits (a 64 x 64 grid has 4096 cells) and rows 32: DQL's tables over
        # concrete states hold about 660k rows per agent and trial
        self.keys = np.zeros((capacity, width), np.int16)
        self.owner = np.full(capacity, EMPTY, np.int32)
        self.q = np.full((0 if sparse else capacity, n_actions), UNSEEN)
        self.best = np.zeros(capacity)
        self.policy = np.full(capacity, EMPTY, np.int16)
        self.index = np.full(_index_size(capacity), EMPTY, np.int32)
        self.counts = np.zeros(5, np.int64)  # an array, so compiled code can add rows
        self.free = np.zeros(capacity, np.int32)  # the dropped rows, reused first
        # a sparse table's chains: each row's first entry, then per entry (action, next)
        # and value, and the freed entries, reused first
        pool = capacity if sparse else 0
        self.head = np.full(pool, EMPTY, np.int32)
        self.links = np.zeros((pool, 2), np.int32)
        self.values = np.zeros(pool)
        self.free_entries = np.zeros(pool, np.int32)
        self.entries = np.zeros(slots, np.int64)
        """Per slot, the (state, action) values updated at least once."""
        self._arrays: tuple[np.ndarray, ...] = ()

    @property
    def capacity(self) -> int:
        """Rows the arrays hold before they grow again."""
        return len(self.owner)

    def reserve(self, n: int, entries: int | None = None) -> None:
        """Room for ``n`` more rows and ``entries`` more values (default ``n``: a tick
        updates one value per row it touches): grows the arrays if the free rows do
        not suffice, and rebuilds the index (dropping tombstones) when its size changes
        with the rows' or it would be over half full. Rebuilding the index of DQL's
        tables takes seconds, and growing the rows by half leaves its size unchanged in
        about two growths of five."""
        rows, free, cells, used, freed = self.counts.tolist()
        if self.sparse:
            need = used + max(0, (n if entries is None else entries) - freed)
            if need > len(self.values):
                pool = _grown(len(self.values), need)
                _extend(self.links, pool, 0)
                _extend(self.values, pool, 0.0)
                _extend(self.free_entries, pool, 0)
        need = rows + max(0, n - free)
        if need > len(self.owner):
            capacity = _grown(len(self.owner), need)
            values = (self.head, EMPTY) if self.sparse else (self.q, UNSEEN)
            per_row = (self.keys, 0), (self.owner, EMPTY), (self.best, 0.0), (self.policy, EMPTY)
            for grown, fill in (*per_row, (self.free, 0), values):
                _extend(grown, capacity, fill)
        size = _index_size(len(self.owner))
        if size == len(self.index) and cells + n <= size // 2:
            return
        self.index = np.full(size, EMPTY, np.int32)
        self._arrays = ()
        self.counts[CELLS] = rehash(self.index, self.keys, self.owner, rows)

    def arrays(self) -> tuple[np.ndarray, ...]:
        """The arrays the compiled rules take, in :class:`Arrays` order, as a plain tuple:
        numba takes a call's arguments apart in half the time when it is not a NamedTuple.
        Built again only when the index is replaced: the others grow in place."""
        if not self._arrays:
            self._arrays = tuple(getattr(self, name) for name in Arrays._fields)
        return self._arrays

    def rows_of(self, slot: int) -> np.ndarray:
        """The rows a slot owns, in row order."""
        return np.flatnonzero(self.owner[: int(self.counts[ROWS])] == slot)

    def drop(self, slot: int) -> None:
        """Forget a slot's rows: they go, cleared, to the free list that :func:`add`
        takes from, and their index cells stay as tombstones (no key matches a row of
        another owner) until :meth:`reserve` rebuilds the index."""
        rows = self.rows_of(slot)
        self.owner[rows] = EMPTY
        if self.sparse:
            free_chains(self.head, self.links, self.counts, self.free_entries, rows)
        else:
            self.q[rows] = UNSEEN
        self.best[rows], self.policy[rows] = 0.0, EMPTY
        free = int(self.counts[FREE])
        self.free[free : free + len(rows)] = rows
        self.counts[FREE] += len(rows)
        self.entries[slot] = 0

    def export(self, slot: int) -> dict:
        """A slot's rows as plain data: key tuple -> (Q(s, .), max, pi)."""
        rows = self.rows_of(slot)
        keys = map(tuple, self.keys[rows].tolist())
        q = map(self.row_values, rows.tolist()) if self.sparse else self.q[rows].tolist()
        values = zip(q, self.best[rows].tolist(), self.policy[rows].tolist())
        return {"rows": dict(zip(keys, values)), "entries": int(self.entries[slot])}

    def row_values(self, row: int) -> list[float]:
        """Q(row, .) as a dense list (``UNSEEN`` where never updated)."""
        if not self.sparse:
            return self.q[row].tolist()
        values = [UNSEEN] * self.n_actions
        entry = int(self.head[row])
        while entry != EMPTY:
            values[int(self.links[entry, ACTION])] = float(self.values[entry])
            entry = int(self.links[entry, NEXT])
        return values

    def load(self, slot: int, data: dict) -> None:
        """Replace a slot's rows with an :meth:`export`."""
        self.drop(slot)
        self.reserve(len(data["rows"]), sum(v >= 0 for q, _, _ in data["rows"].values() for v in q))
        for key, (q, best, policy) in data["rows"].items():
            row = add(
                self.index, self.keys, self.owner, self.counts, self.free, slot, np.array(key, np.int32)
            )
            if self.sparse:
                for action, value in enumerate(q):
                    if value >= 0:
                        entry = chain_entry(
                            self.head, self.links, self.values, self.counts, self.free_entries, row, action
                        )
                        self.values[entry] = value
            else:
                self.q[row] = q
            self.best[row], self.policy[row] = best, policy
        self.entries[slot] = data["entries"]

    def lookup(self, slot: int, key: tuple[int, ...]) -> int:
        """The row of ``key`` in ``slot``, or ``EMPTY``."""
        return find(self.index, self.keys, self.owner, slot, np.array(key, np.int32))

    def memory_bytes(self, slot: int) -> int:
        """Bytes a slot's rows take: key, owner, values, max, policy, free cell and two
        index cells each; a sparse row its chain's head and, per entry, links, value and
        free cell."""
        common = self.keys[0].nbytes + 4 + 8 + 2 + 4 + 2 * 4
        if self.sparse:
            return len(self.rows_of(slot)) * (common + 4) + int(self.entries[slot]) * (8 + 8 + 4)
        return len(self.rows_of(slot)) * (common + self.q[0].nbytes)


def _grown(capacity: int, need: int) -> int:
    """A capacity for ``need`` that grows by half: doubling would leave a quarter of
    DQL's tables unused on average, gigabytes at 70 trials."""
    while capacity < need:
        capacity += max(capacity // 2, 1024)
    return capacity


def _extend(array: np.ndarray, length: int, fill: float) -> None:
    """Grow ``array`` to ``length`` rows in place, the new ones set to ``fill``.

    In place, by ``realloc``: a large block is remapped rather than copied, so a
    growing table never holds its old and new arrays at once. Nothing keeps a view of
    a table's arrays (compiled code only borrows them for a call), which is what
    ``refcheck=False`` takes on trust.
    """
    old = len(array)
    array.resize((length, *array.shape[1:]), refcheck=False)
    array[old:] = fill


def _index_size(capacity: int) -> int:
    """Index cells for ``capacity`` rows: a power of two (for the mask) and at least two
    cells per row (at most half full)."""
    return 1 << max(1, 2 * capacity - 1).bit_length()


@kernel(inline=True)
def _hash(slot: int, key: np.ndarray) -> np.uint64:
    h = np.uint64(14695981039346656037) ^ np.uint64(slot)
    for code in key:
        h = (h ^ np.uint64(code)) * np.uint64(1099511628211)
    return h ^ (h >> np.uint64(29))


@kernel(inline=True)
def _is_key(keys: np.ndarray, row: int, key: np.ndarray) -> bool:
    # element by element, not the row view keys[row] (see the note above agent.kappa)
    for j in range(len(key)):
        if keys[row, j] != key[j]:
            return False
    return True


@kernel(inline=True)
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


@kernel(inline=True, export=(INT, (ARRAYS.index, ARRAYS.keys, ARRAYS.owner, INT, _KEY)))
def find(index: np.ndarray, keys: np.ndarray, owner: np.ndarray, slot: int, key: np.ndarray) -> int:
    """The row of (slot, key), or ``EMPTY``."""
    return index[_probe(index, keys, owner, slot, key)]


@kernel(inline=True)
def _take(counts: np.ndarray, free: np.ndarray, n_free: int, n_used: int) -> int:
    """The last of the ``counts[n_free]`` freed places in ``free`` if any, else the next
    place never used (``counts[n_used]``)."""
    if counts[n_free]:
        counts[n_free] -= 1
        return free[counts[n_free]]
    taken = counts[n_used]
    counts[n_used] = taken + 1
    return taken


@kernel(
    inline=True,
    export=(INT, (ARRAYS.index, ARRAYS.keys, ARRAYS.owner, ARRAYS.counts, ARRAYS.free, INT, _KEY)),
)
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
        row = _take(counts, free, FREE, ROWS)
        for j in range(len(key)):
            keys[row, j] = key[j]
        owner[row] = slot
        index[cell] = row
        counts[CELLS] += 1
    return index[cell]


@kernel(export=(INT, (ARRAYS.index, ARRAYS.keys, ARRAYS.owner, INT)))
def rehash(index: np.ndarray, keys: np.ndarray, owner: np.ndarray, rows: int) -> int:
    """Index every owned row of the first ``rows`` in an empty ``index``; return how many."""
    cells = 0
    for row in range(rows):
        if owner[row] != EMPTY:
            index[_probe(index, keys, owner, owner[row], keys[row])] = row
            cells += 1
    return cells


@kernel(
    inline=True,
    export=(INT, (ARRAYS.head, ARRAYS.links, ARRAYS.values, ARRAYS.counts, ARRAYS.free_entries, INT, INT)),
)
def chain_entry(
    head: np.ndarray,
    links: np.ndarray,
    values: np.ndarray,
    counts: np.ndarray,
    free_entries: np.ndarray,
    row: int,
    action: int,
) -> int:
    """The entry of ``action`` in a sparse ``row``, a new one (value ``UNSEEN``) if it
    has none, linked in action order (room must be reserved)."""
    before = np.int32(EMPTY)  # the type of head[row], so pycc types it too
    entry = head[row]
    while entry != EMPTY and links[entry, ACTION] < action:
        before = entry
        entry = links[entry, NEXT]
    if entry != EMPTY and links[entry, ACTION] == action:
        return entry
    new = _take(counts, free_entries, FREE_ENTRIES, ENTRIES)
    links[new, ACTION] = action
    links[new, NEXT] = entry
    values[new] = UNSEEN
    if before == EMPTY:
        head[row] = new
    else:
        links[before, NEXT] = new
    return new


@kernel(export=(VOID, (ARRAYS.head, ARRAYS.links, ARRAYS.counts, ARRAYS.free_entries, array("i8"))))
def free_chains(
    head: np.ndarray, links: np.ndarray, counts: np.ndarray, free_entries: np.ndarray, rows: np.ndarray
) -> None:
    """Give the entries of ``rows`` back to the pool and empty their chains."""
    for row in rows:
        entry = head[row]
        while entry != EMPTY:
            free_entries[counts[FREE_ENTRIES]] = entry
            counts[FREE_ENTRIES] += 1
            entry = links[entry, NEXT]
        head[row] = EMPTY
