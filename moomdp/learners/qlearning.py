"""Tabular Q-learning with a learning rate, the update of the SAQL and MAQL baselines.

    Q(s, a) <- Q(s, a) + alpha * (r + gamma * max_a' Q(s', a') - Q(s, a))

Epsilon-greedy, greedy ties broken by the seeded generator among the tied actions in
action order. A value never updated counts as 0; rewards are non-negative, so every
value stays >= 0. MAQL's table is over joint actions (index ``sum(a_i * q ** (m - 1 -
i))``) and each agent acts on its own part of the greedy joint action.

Like :mod:`moomdp.learners.dooq`, each rule works on one row of a :class:`moomdp.learners.qtable.QTable`
and is compiled; the ``sparse_`` rules are the same on a sparse table's chains.
"""

from __future__ import annotations

import numpy as np

from moomdp.core import mt19937
from moomdp.core.compiled import kernel
from moomdp.learners.qtable import ACTION, EMPTY, NEXT, UNSEEN, chain_entry


@kernel(inline=True)
def max_value(q: np.ndarray, row: int) -> float:
    """max_a Q(row, a), 0 for a state never updated."""
    best = 0.0
    if row != EMPTY:
        for a in range(q.shape[1]):  # not the row view q[row]: see agent.kappa
            best = max(best, q[row, a])
    return best


@kernel(inline=True)
def update(q: np.ndarray, row: int, action: int, target: float, alpha: float) -> int:
    """One backup of Q(row, action) towards ``target``; return 1 if the entry was new."""
    old = q[row, action]
    q[row, action] = backup(old, target, alpha)
    return 1 if old < 0 else 0


@kernel(inline=True)
def backup(old: float, target: float, alpha: float) -> float:
    """``old`` moved towards ``target`` by ``alpha``; an ``old`` never updated counts as 0."""
    if old < 0:
        old = 0.0
    return old + alpha * (target - old)


@kernel(inline=True)
def greedy(q: np.ndarray, row: int, mt: np.ndarray, pos: np.ndarray, stream: int) -> int:
    """An action of maximal value, ties drawn from generator ``stream``."""
    n = q.shape[1]
    if row == EMPTY:
        return 0 if n == 1 else mt19937.below(mt, pos, stream, n)
    best = max_value(q, row)
    ties = 0
    first = 0
    for a in range(n):
        if max(q[row, a], 0.0) == best:
            if ties == 0:
                first = a
            ties += 1
    if ties == 1:
        return first
    pick = mt19937.below(mt, pos, stream, ties)
    for a in range(n):
        if max(q[row, a], 0.0) == best:
            if pick == 0:
                return a
            pick -= 1
    return first


@kernel(inline=True)
def explore_or(
    explore: bool, epsilon: float, moves: int, mt: np.ndarray, pos: np.ndarray, stream: int
) -> int:
    """A random one of the ``moves`` actions with probability ``epsilon`` when
    ``explore``, else -1 (act greedily)."""
    if explore and mt19937.uniform(mt, pos, stream) < epsilon:
        return mt19937.below(mt, pos, stream, moves)
    return -1


@kernel(inline=True)
def act(
    q: np.ndarray,
    row: int,
    explore: bool,
    epsilon: float,
    moves: int,
    place: int,
    mt: np.ndarray,
    pos: np.ndarray,
    stream: int,
) -> int:
    """Epsilon-greedy when ``explore`` over the ``moves`` actions it sends; the greedy
    action is the table's, ``// place % moves`` (MAQL: its part of a joint action;
    ``place`` is 1 when the table is over its own actions)."""
    action = explore_or(explore, epsilon, moves, mt, pos, stream)
    return action if action >= 0 else greedy(q, row, mt, pos, stream) // place % moves


@kernel(inline=True)
def sparse_max_value(head: np.ndarray, links: np.ndarray, values: np.ndarray, row: int) -> float:
    """:func:`max_value` on a sparse row: the values never updated count as 0."""
    best = 0.0
    if row != EMPTY:
        entry = head[row]
        while entry != EMPTY:
            best = max(best, values[entry])
            entry = links[entry, NEXT]
    return best


@kernel(inline=True)
def sparse_value(head: np.ndarray, links: np.ndarray, values: np.ndarray, row: int, action: int) -> float:
    """Q(row, action) on a sparse row, ``UNSEEN`` if it has no entry."""
    entry = head[row]
    while entry != EMPTY and links[entry, ACTION] < action:
        entry = links[entry, NEXT]
    if entry != EMPTY and links[entry, ACTION] == action:
        return values[entry]
    return UNSEEN


@kernel(inline=True)
def sparse_update(
    head: np.ndarray,
    links: np.ndarray,
    values: np.ndarray,
    counts: np.ndarray,
    free_entries: np.ndarray,
    row: int,
    action: int,
    target: float,
    alpha: float,
) -> int:
    """:func:`update` on a sparse row; return 1 if the entry was new."""
    entry = chain_entry(head, links, values, counts, free_entries, row, action)
    old = values[entry]
    values[entry] = backup(old, target, alpha)
    return 1 if old < 0 else 0


@kernel(inline=True)
def sparse_greedy(
    head: np.ndarray,
    links: np.ndarray,
    values: np.ndarray,
    n: int,
    row: int,
    mt: np.ndarray,
    pos: np.ndarray,
    stream: int,
) -> int:
    """:func:`greedy` on a sparse row of ``n`` actions."""
    best = sparse_max_value(head, links, values, row)
    if best == 0.0:  # every action ties, the ones never updated included
        return 0 if n == 1 else mt19937.below(mt, pos, stream, n)
    ties = 0
    first = 0
    entry = head[row]
    while entry != EMPTY:
        if values[entry] == best:
            if ties == 0:
                first = links[entry, ACTION]
            ties += 1
        entry = links[entry, NEXT]
    if ties == 1:
        return first
    pick = mt19937.below(mt, pos, stream, ties)
    entry = head[row]
    while entry != EMPTY:
        if values[entry] == best:
            if pick == 0:
                return links[entry, ACTION]
            pick -= 1
        entry = links[entry, NEXT]
    return first


@kernel(inline=True)
def sparse_act(
    head: np.ndarray,
    links: np.ndarray,
    values: np.ndarray,
    n: int,
    row: int,
    explore: bool,
    epsilon: float,
    moves: int,
    place: int,
    mt: np.ndarray,
    pos: np.ndarray,
    stream: int,
) -> int:
    """:func:`act` on a sparse row of ``n`` actions."""
    action = explore_or(explore, epsilon, moves, mt, pos, stream)
    if action >= 0:
        return action
    return sparse_greedy(head, links, values, n, row, mt, pos, stream) // place % moves
