"""Seeded generators: every random draw comes from (run seed, trial, component).

A component's generator depends only on those three values, never on timing,
process layout or start order, which is what makes every mode give the same numbers.
"""

from __future__ import annotations

import random
import zlib

import numpy as np


def generator(seed: int, trial: int, component: str) -> random.Random:
    """The generator of ``component`` (e.g. ``"env"``, ``"miner-1"``) in ``trial``.

    ``random.Random`` rather than numpy: the hot path draws single scalars, where it
    is several times faster, and its state is a plain tuple that checkpoints easily.
    """
    entropy = [seed, trial, zlib.crc32(component.encode())]
    (state,) = np.random.SeedSequence(entropy).generate_state(1, dtype=np.uint64)
    return random.Random(int(state))


def below(rng: random.Random, n: int) -> int:
    """``rng.randrange(n)`` for ``n >= 1``, drawn exactly as it does (getrandbits with
    rejection), without its argument checks: on the hot path those cost more than
    the draw."""
    k = n.bit_length()
    r = rng.getrandbits(k)
    while r >= n:
        r = rng.getrandbits(k)
    return r
