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
