"""Python's ``random.Random`` (MT19937) in compiled code, one stream per trial.

The compiled hot path draws from the same per-trial generators as
:func:`moomdp.core.seeding.generator` and continues their streams bit for bit:
``random()`` and ``getrandbits(k)`` are computed exactly as CPython computes them,
and a stream converts to and from a ``random.Random`` state at any point, so
checkpoints keep holding plain ``getstate()`` tuples. A set of streams is an
``(n, 624)`` uint32 array of MT states and an ``(n,)`` int64 array of positions.
"""

from __future__ import annotations

import random

import numpy as np

from moomdp.core.compiled import kernel

N, M = 624, 397


def streams(n: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` empty streams (load each with :func:`load` before drawing)."""
    return np.zeros((n, N), np.uint32), np.full(n, N, np.int64)


def load(mt: np.ndarray, pos: np.ndarray, i: int, state: tuple) -> None:
    """Set stream ``i`` to a ``random.Random.getstate()``."""
    version, internal, _ = state
    if version != 3 or len(internal) != N + 1:
        raise ValueError("not a random.Random state")
    mt[i] = internal[:N]
    pos[i] = internal[N]


def state_of(mt: np.ndarray, pos: np.ndarray, i: int) -> tuple:
    """Stream ``i`` as a ``random.Random.getstate()``."""
    return (3, (*mt[i].tolist(), int(pos[i])), None)


def generator_of(mt: np.ndarray, pos: np.ndarray, i: int) -> random.Random:
    """A ``random.Random`` that continues stream ``i``."""
    rng = random.Random()
    rng.setstate(state_of(mt, pos, i))
    return rng


@kernel(inline=True)
def next32(mt: np.ndarray, pos: np.ndarray, i: int) -> np.uint32:
    """The next 32-bit output of stream ``i`` (CPython's ``genrand_uint32``)."""
    # mt[i, j], never the row view mt[i] (see the note above agent.kappa)
    k = pos[i]
    if k >= N:
        for j in range(N):
            y = (mt[i, j] & np.uint32(0x80000000)) | (mt[i, (j + 1) % N] & np.uint32(0x7FFFFFFF))
            v = mt[i, (j + M) % N] ^ (y >> np.uint32(1))
            if y & np.uint32(1):
                v ^= np.uint32(0x9908B0DF)
            mt[i, j] = v
        k = 0
    y = mt[i, k]
    pos[i] = k + 1
    y ^= y >> np.uint32(11)
    y ^= (y << np.uint32(7)) & np.uint32(0x9D2C5680)
    y ^= (y << np.uint32(15)) & np.uint32(0xEFC60000)
    y ^= y >> np.uint32(18)
    return y


@kernel(inline=True)
def uniform(mt: np.ndarray, pos: np.ndarray, i: int) -> float:
    """``random()``: 53 random bits from two outputs, in [0, 1)."""
    a = next32(mt, pos, i) >> np.uint32(5)
    b = next32(mt, pos, i) >> np.uint32(6)
    return (a * 67108864.0 + b) * (1.0 / 9007199254740992.0)


@kernel(inline=True)
def below(mt: np.ndarray, pos: np.ndarray, i: int, n: int) -> int:
    """``randrange(n)`` for ``1 <= n < 2**32``: ``getrandbits(n.bit_length())`` until
    the draw is below ``n``, as CPython's ``_randbelow`` does."""
    k = 0
    while (n >> k) > 0:
        k += 1
    shift = np.uint32(32 - k)
    r = np.int64(next32(mt, pos, i) >> shift)  # int64, not uint64: mixed with int64 that is a float
    while r >= n:
        r = np.int64(next32(mt, pos, i) >> shift)
    return r
