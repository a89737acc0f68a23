"""How long a Q-table takes to grow, with and without rebuilding its hash index.

    python benchmarks/growth.py [--rows 46e6]

Fills one table of DQL's shape (a key of 9 codes, 4 actions, 70 trials) with random
keys up to ``--rows`` rows and times every growth in ``QTable.reserve`` (the 52
million rows it then has room for take about 4 GB). The rows grow by half; the index,
a power of two, doubles in about three growths of five, and only then is rebuilt.
After a growth that kept its index, the script also times the rebuild it saved (what
a rebuild on every growth would cost) and prints the ratio. A DQL agent of the full
experiment holds about 46 million rows by the end; its three agents grow at the same
tick, so the lockstep waits for the slowest.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from moomdp.learners.qtable import CELLS, EMPTY, ROWS, QTable, rehash

BATCH = 200_000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=float, default=46e6, help="rows to fill (default 46e6)")
    rows = int(parser.parse_args().rows)
    table = QTable(width=9, n_actions=4, slots=70)
    rng = np.random.default_rng(0)
    print("     rows before -> after      index cells   rebuilt   seconds   a rebuild would add")
    while int(table.counts[ROWS]) < rows:
        capacity, index = table.capacity, table.index
        start = time.perf_counter()
        table.reserve(BATCH)
        took = time.perf_counter() - start
        if table.capacity != capacity:
            line = f"{capacity:>16,} -> {table.capacity:>11,} {len(table.index):>15,}"
            if table.index is not index:
                print(f"{line} {'yes':>9} {took:>9.2f}", flush=True)
            else:
                saved = time_rebuild(table)
                ratio = (took + saved) / took
                print(f"{line} {'no':>9} {took:>9.2f} {saved:>10.2f} ({ratio:.1f}x)", flush=True)
        # rows added as add() would, but not indexed: reserve() indexes them when it rebuilds
        used = int(table.counts[ROWS])
        table.keys[used : used + BATCH] = rng.integers(0, 400, (BATCH, 9), dtype=np.int16)
        table.owner[used : used + BATCH] = rng.integers(0, 70, BATCH, dtype=np.int32)
        table.counts[ROWS] += BATCH
        table.counts[CELLS] += BATCH


def time_rebuild(table: QTable) -> float:
    """Seconds to rebuild ``table``'s index in a fresh array of the same size."""
    start = time.perf_counter()
    index = np.full(len(table.index), EMPTY, np.int32)
    rehash(index, table.keys, table.owner, int(table.counts[ROWS]))
    return time.perf_counter() - start


if __name__ == "__main__":
    main()
