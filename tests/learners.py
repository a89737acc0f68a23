"""Helpers for the learner tests: bare rows and streams, and one-entry ticks of an agent."""

import random

import numpy as np

from moomdp.core import mt19937
from moomdp.learners.agent import CODE, Entries
from moomdp.learners.qtable import EMPTY, UNSEEN


def rows(n_rows, n_actions):
    """(q, best, policy) of ``n_rows`` states never updated."""
    return np.full((n_rows, n_actions), UNSEEN), np.zeros(n_rows), np.full(n_rows, EMPTY, np.int16)


def stream(seed):
    """One compiled stream that continues ``random.Random(seed)``."""
    mt, pos = mt19937.streams(1)
    mt19937.load(mt, pos, 0, random.Random(seed).getstate())
    return mt, pos


def read_only(values, dtype) -> np.ndarray:
    """An array as the runtime hands the kernels a state message's: read-only, so that a
    test runs the kernels the runtime compiled rather than compiling them again."""
    array = np.array(values, dtype)
    array.flags.writeable = False
    return array


def observe(agent, episode, step, evaluation, reward, done, codes, joint=None, trial=0):
    """One entry through ``agent.observe`` (``codes``: each class's, in the domain's
    order); returns its action."""
    u4 = lambda v: read_only([v], np.uint32)  # noqa: E731
    u1 = lambda v: read_only([v], np.uint8)  # noqa: E731
    entries = Entries(
        u4(trial), u4(episode), u4(step), u1(evaluation), read_only([reward], np.float64), u1(done),
        read_only([[code for cls in codes.values() for code in cls]], CODE),
    )  # fmt: skip
    actions, sizes = np.empty(1, np.uint8), np.empty(1, np.uint32)
    joint = None if joint is None else read_only([joint], np.uint8)
    fault = agent.observe(entries, np.arange(1), joint, actions, sizes)
    assert fault == "", fault
    return int(actions[0])
