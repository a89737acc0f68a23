"""The compiled generator continues random.Random's streams bit for bit."""

import random

import numpy as np
import pytest
from numba import njit

from moomdp.core import mt19937


@njit
def draw(mt, pos, kinds, out):
    for j in range(len(kinds)):
        out[j] = mt19937.uniform(mt, pos, 1) if kinds[j] == 0 else mt19937.below(mt, pos, 1, kinds[j])


@pytest.mark.parametrize("seed", [0, 12345, 2**61 + 7])
def test_uniform_and_below_draw_what_random_and_randrange_draw(seed):
    reference = random.Random(seed)
    reference.random()  # somewhere inside a block of 624 outputs
    mt, pos = mt19937.streams(3)  # stream 1 of 3: the others stay untouched
    mt19937.load(mt, pos, 1, reference.getstate())
    sizes = [0, 1, 2, 3, 5, 6, 15, 125, 216, 2**31 + 1]
    kinds = np.array([sizes[i % len(sizes)] for i in range(5000)], np.int64)  # crosses several blocks
    out = np.zeros(len(kinds))
    draw(mt, pos, kinds, out)
    expected = [reference.random() if k == 0 else reference.randrange(k) for k in kinds.tolist()]
    assert out.tolist() == expected
    assert mt19937.state_of(mt, pos, 1) == reference.getstate()
    assert not mt[0].any() and not mt[2].any()
    assert mt19937.generator_of(mt, pos, 1).random() == reference.random()


def test_load_refuses_what_is_not_a_random_state():
    mt, pos = mt19937.streams(1)
    with pytest.raises(ValueError):
        mt19937.load(mt, pos, 0, (2, (0,) * 625, None))
