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

    ``random.Random``: its state is a plain tuple that checkpoints easily, and the
    compiled hot path continues its stream bit for bit (:mod:`moomdp.core.mt19937`).
    """
    (state,) = _sequence(seed, trial, component).generate_state(1, dtype=np.uint64)
    return random.Random(int(state))


def numpy_generator(seed: int, trial: int, component: str) -> np.random.Generator:
    """The generator of ``component`` in ``trial`` as numpy's, for a learner of your
    own (:mod:`moomdp.learners.learner`); a stream of its own, not :func:`generator`'s."""
    return np.random.default_rng(_sequence(seed, trial, component).spawn(1)[0])


def _sequence(seed: int, trial: int, component: str) -> np.random.SeedSequence:
    return np.random.SeedSequence([seed, trial, zlib.crc32(component.encode())])
