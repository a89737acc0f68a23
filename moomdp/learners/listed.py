"""SAQL over the action list of a state, as BURLAP 2 kept it: the ``saql-updates-by-name``
quirk.

The list holds the (agent, action) pairs applicable in the state (``Domain.available``),
the domain's targeted action (``Domain.targeted``) once for each object the agent acts on
and not at all without one. Exploration draws an entry of the list, greedy an entry of
maximal value with ties drawn among the list's entries. An update goes to the first
applicable pair, in agent order, with the same action as the one taken: BURLAP 2 compared
actions by name, so every miner's move north updated the first miner's that could move
north. The other entries stay 0 and still take part in the greedy choice.

The table's rows are dense over the (agent, action) pairs, agent after agent; ``where`` is
the tuple (target, plain, radix, agents, lo, hi) of :mod:`moomdp.learners.targeted`, plain
being each agent's actions. As in :mod:`moomdp.learners.targeted`, the functions the
agents' kernels call are compiled on their own.
"""

from __future__ import annotations

import numpy as np

from moomdp.core import mt19937
from moomdp.core.compiled import kernel
from moomdp.learners.qtable import EMPTY
from moomdp.learners.targeted import acted_on


@kernel(inline=True)
def entries(
    objects: np.ndarray, i: int, pair: int, available: np.ndarray, acts_on: np.ndarray, where: tuple
) -> int:
    """How many entries (agent, action) pair ``pair`` has in entry ``i``'s action list."""
    target, plain, radix, agents, lo, hi = where
    agent, action = pair // plain, pair % plain
    own = objects[i, agents + agent]
    if not available[agent, action, own]:
        return 0
    return 1 if action != target else acted_on(objects, i, agent, acts_on, where)


@kernel
def named(
    objects: np.ndarray, i: int, pair: int, available: np.ndarray, acts_on: np.ndarray, where: tuple, n: int
) -> int:
    """The pair an update of ``pair`` goes to: the first of the ``n`` pairs in the list
    with the same action."""
    plain = where[1]
    for first in range(pair % plain, n, plain):
        if entries(objects, i, first, available, acts_on, where) > 0:
            return first
    return pair


@kernel
def act(
    q: np.ndarray,
    row: int,
    objects: np.ndarray,
    i: int,
    available: np.ndarray,
    acts_on: np.ndarray,
    where: tuple,
    explore: bool,
    epsilon: float,
    n: int,
    mt: np.ndarray,
    pos: np.ndarray,
    stream: int,
) -> int:
    """Epsilon-greedy over the list's entries when ``explore``, else greedy: a pair of
    maximal value, ties weighed by their entries (at a value of 0 a pair's every entry
    ties; above it, only the one that is updated)."""
    best = -1.0  # exploring: every entry alike
    if not (explore and mt19937.uniform(mt, pos, stream) < epsilon):
        best = 0.0
        if row != EMPTY:
            for pair in range(n):
                if q[row, pair] > best and entries(objects, i, pair, available, acts_on, where) > 0:
                    best = q[row, pair]
    total = 0
    for pair in range(n):
        total += _weight(q, row, pair, best, objects, i, available, acts_on, where)
    if total == 0:
        return 0
    pick = mt19937.below(mt, pos, stream, total)
    for pair in range(n):
        pick -= _weight(q, row, pair, best, objects, i, available, acts_on, where)
        if pick < 0:
            return pair
    return 0


@kernel(inline=True)
def _weight(
    q: np.ndarray,
    row: int,
    pair: int,
    best: float,
    objects: np.ndarray,
    i: int,
    available: np.ndarray,
    acts_on: np.ndarray,
    where: tuple,
) -> int:
    """The entries of ``pair`` among those drawn from: all of them while ``best`` is 0 (a
    tie of every entry) or below (exploring), else the updated one if its value is ``best``."""
    listed = entries(objects, i, pair, available, acts_on, where)
    if best <= 0.0:
        return listed
    return 1 if listed > 0 and q[row, pair] == best else 0
