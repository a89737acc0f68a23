"""Table II of the paper: the state and action space sizes each learner faces.

w cells, m miners, p gold pieces, q individual actions. A collected piece has no
position, so gold positions range over w + 1 values; abstracted objects count as
multisets (C(n + k - 1, k) multisets of k objects over n values).
"""

from __future__ import annotations

from math import comb


def table2(w: int, m: int, p: int, q: int) -> dict[str, tuple[int, int]]:
    """|S| and |A| of one learner, per algorithm."""
    gold_multisets = comb(p + w, p)  # multisets of p pieces over w cells + "collected"
    others = comb(m + w - 2, m - 1)  # multisets of the m - 1 other miners over w cells
    return {
        "saql": (w**m * gold_multisets, q * m),
        "maql": (w * others * gold_multisets, q**m),
        "dooq": (w * others * gold_multisets, q),
        "iql": (w * others * gold_multisets, q),
        "dql": (w**m * (w + 1) ** p, q),
    }
