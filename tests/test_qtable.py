"""The Q-table rows: every key finds its own row, across growth, drops and trials."""

import random

import numpy as np

from moomdp.core import mt19937
from moomdp.learners import qlearning
from moomdp.learners.qtable import EMPTY, ENTRIES, FREE_ENTRIES, QTable, add


def test_rows_are_found_again_after_growing_far_past_the_capacity():
    table = QTable(width=3, n_actions=2, slots=2, capacity=16)
    keys = [(a, b, c) for a in range(20) for b in range(20) for c in range(3)]  # 1200 > 4 x 16
    table.load(1, {"rows": {k: ([1.0, -1.0], 1.0, 0) for k in keys}, "entries": len(keys)})
    assert len(table.index) & (len(table.index) - 1) == 0 and len(table.index) >= 2 * len(keys)
    assert [table.lookup(1, k) for k in keys] == list(range(len(keys)))
    assert table.lookup(0, keys[0]) == EMPTY  # same key, another trial
    table.load(0, {"rows": {keys[0]: ([0.5, 2.0], 2.0, 1)}, "entries": 2})
    table.drop(1)
    assert table.lookup(1, keys[0]) == EMPTY and table.q[table.lookup(0, keys[0])].tolist() == [0.5, 2.0]
    assert table.export(0) == {"rows": {keys[0]: ([0.5, 2.0], 2.0, 1)}, "entries": 2}
    assert table.memory_bytes(1) == 0 and table.memory_bytes(0) > 0
    assert np.array_equal(table.rows_of(0), [len(keys)])


def test_growing_rebuilds_the_index_only_when_its_size_changes():
    """Rebuilding DQL's index takes seconds; rows grown by half often keep its size."""
    table = QTable(width=1, n_actions=1, slots=1, capacity=1024)
    growths = []  # (rows, index cells, whether the index was rebuilt)
    for r in range(20_000):
        rows, index = len(table.owner), table.index
        table.reserve(1)
        if len(table.owner) != rows:
            growths.append((len(table.owner), len(table.index), table.index is not index))
        add(table.index, table.keys, table.owner, table.counts, table.free, 0, np.array([r], np.int32))
    assert growths == [
        (2048, 4096, True), (3072, 8192, True), (4608, 16384, True), (6912, 16384, False),
        (10368, 32768, True), (15552, 32768, False), (23328, 65536, True),
    ]  # fmt: skip
    assert [table.lookup(0, (r,)) for r in range(20_000)] == list(range(20_000))


def test_rows_of_a_dropped_trial_are_reused_cleared_without_growing_or_filling_the_index():
    table = QTable(width=2, n_actions=2, slots=40, capacity=32)
    keys = [(a, b) for a in range(4) for b in range(4)]
    table.load(0, {"rows": {k: ([9.0, 8.0], 9.0, 0) for k in keys[:4]}, "entries": 8})  # stays
    for slot in range(1, 40):  # 39 trials one after another: 624 rows, 16 at a time
        assert all(table.lookup(slot, k) == EMPTY for k in keys)
        table.load(slot, {"rows": {k: ([float(slot), -1.0], float(slot), 0) for k in keys}, "entries": 16})
        assert [table.q[table.lookup(slot, k)].tolist() for k in keys] == [[float(slot), -1.0]] * 16
        assert table.lookup(slot - 1, keys[5]) == EMPTY
        table.drop(slot)
    assert len(table.owner) == 32 and table.counts.tolist()[:2] == [20, 16]
    assert [table.q[table.lookup(0, k)].tolist() for k in keys[:4]] == [[9.0, 8.0]] * 4
    fresh = table.free[table.counts[1] - 1]  # the next row add hands out: cleared
    assert table.q[fresh].tolist() == [-1.0, -1.0] and table.best[fresh] == 0 and table.policy[fresh] == EMPTY


def _rows(table, n):
    table.reserve(n, 1000)
    return [
        add(table.index, table.keys, table.owner, table.counts, table.free, 0, np.array([r], np.int32))
        for r in range(n)
    ]


def test_sparse_rows_give_the_numbers_and_draws_of_dense_rows():
    n_actions = 125
    dense, sparse = (QTable(1, n_actions, slots=1, capacity=8, sparse=s) for s in (False, True))
    (rows,) = {tuple(_rows(t, 4)) for t in (dense, sparse)}
    streams = [mt19937.streams(1) for _ in range(2)]
    for mt, pos in streams:
        mt19937.load(mt, pos, 0, random.Random(7).getstate())
    rng = random.Random(3)
    picks = []
    for _ in range(600):
        row, action = rng.choice(rows), rng.randrange(n_actions)
        target = rng.choice([0.0, 5.0])  # equal targets from 0 make equal values: ties
        new = qlearning.update(dense.q, row, action, target, 0.2)
        chains = sparse.head, sparse.links, sparse.values
        assert new == qlearning.sparse_update(
            *chains, sparse.counts, sparse.free_entries, row, action, target, 0.2
        )
        assert sparse.row_values(row) == dense.row_values(row)
        probe = rng.choice(rows)
        best = qlearning.max_value(dense.q, probe)
        assert best == qlearning.sparse_max_value(*chains, probe)
        (mt, pos), (smt, spos) = streams
        pick = qlearning.greedy(dense.q, probe, mt, pos, 0)
        assert pick == qlearning.sparse_greedy(*chains, n_actions, probe, smt, spos, 0)
        picks.append((best > 0, pick))
    assert np.array_equal(streams[0][0], streams[1][0]) and streams[0][1][0] == streams[1][1][0]
    assert {b for b, _ in picks} == {True, False} and len({p for _, p in picks}) > 20
    assert sparse.export(0) == dense.export(0)


def test_a_dropped_sparse_trial_gives_its_entries_back():
    table = QTable(1, 125, slots=2, capacity=8, sparse=True)
    pools = set()
    for _ in range(5):
        rows = _rows(table, 4)
        pool = table.head, table.links, table.values, table.counts, table.free_entries  # after growing
        for row in rows:
            for action in (3, 1, 2):  # chains stay in action order
                qlearning.sparse_update(*pool, row, action, 1.0, 0.5)
        assert table.row_values(rows[0])[:5] == [-1.0, 0.5, 0.5, 0.5, -1.0]
        assert table.counts[ENTRIES] == 12 and table.counts[FREE_ENTRIES] == 0
        table.drop(0)
        assert table.counts[FREE_ENTRIES] == 12 and all(table.head[r] == EMPTY for r in rows)
        pools.add(len(table.values))
    assert pools == {8 + 1024}  # the pool grew once, then reused what was given back
