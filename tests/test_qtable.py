"""The Q-table rows: every key finds its own row, across growth, drops and trials."""

import numpy as np

from moomdp.qtable import EMPTY, QTable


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
