"""DOO-Q (Algorithm 1): one agent's local learner over abstract states and own actions.

The table starts at 0 (rewards are non-negative, Assumption 2) and only grows:
    Eq. 1   Q(s, a) <- max{Q(s, a), r + gamma * max_a' Q(s', a')}   (no learning rate)
    Eq. 2   pi(s) <- a only when that update raised max_a Q(s, a)
Greedy action: pi(s) where set, else a seeded random tie-break (an unset pi(s) means
every action of s is still at 0, so all of them tie). Exploration is epsilon-greedy.
The agent never sees the others' actions; pi is what coordinates them.

Both rules work on one row of a :class:`moomdp.learners.qtable.QTable` and are compiled: the
agent node applies them to every trial of a tick in one call (:mod:`moomdp.learners.agent`).
Used as-is by DQL too: the learners differ only in the key they are given (κ with
abstracted classes for DOO-Q, the full concrete state for DQL).
"""

from __future__ import annotations

import numpy as np

from moomdp.core import mt19937
from moomdp.core.compiled import kernel
from moomdp.learners import qlearning
from moomdp.learners.qtable import EMPTY


@kernel(inline=True)
def update(q: np.ndarray, best: np.ndarray, policy: np.ndarray, row: int, action: int, target: float) -> int:
    """Eq. 1 and Eq. 2 for Q(row, action) and ``target`` = r + gamma * max_a' Q(s', a')
    (r alone for a terminal s' or one never updated); return 1 if the entry was new.

    ``best[row]`` is max_a Q(row, a), exact as Eq. 1 never lowers a value, so the
    bootstrap never scans the actions."""
    new = 0
    old = q[row, action]
    if old < 0:
        new = 1
        q[row, action] = max(0.0, target)
    elif target > old:
        q[row, action] = target
    if target > best[row]:
        best[row] = target
        policy[row] = action
    return new


@kernel(inline=True)
def update_on_prior_tie(
    q: np.ndarray, best: np.ndarray, policy: np.ndarray, row: int, action: int, target: float, first: bool
) -> int:
    """Eq. 1 with the cache-on-prior-tie rule (``moomdp.core.algorithms.QUIRKS``): an
    update that raises Q(row, action) sets pi(row) to ``action`` if at least two actions
    tied at the row's maximum before it, else clears pi(row). With ``first``, a first
    visit only sets the entry (the first-visit-reward rule). Returns 1 if the entry was new."""
    old = q[row, action]
    if old < 0 and first:
        q[row, action] = max(0.0, target)
        best[row] = max(best[row], q[row, action])
        return 1
    if target > max(old, 0.0):
        ties = 0
        for a in range(q.shape[1]):
            if max(q[row, a], 0.0) == best[row]:
                ties += 1
        policy[row] = action if ties >= 2 else EMPTY
        q[row, action] = target
        best[row] = max(best[row], target)
    elif old < 0:
        q[row, action] = 0.0
    return 1 if old < 0 else 0


@kernel(inline=True)
def act_on_cache(
    q: np.ndarray,
    policy: np.ndarray,
    row: int,
    explore: bool,
    epsilon: float,
    n_actions: int,
    mt: np.ndarray,
    pos: np.ndarray,
    stream: int,
) -> int:
    """Acting under the cache-on-prior-tie rule: epsilon-greedy over an argmax of Q
    when ``explore``; else pi(row) where set, or an argmax of Q, ties drawn at random."""
    action = qlearning.explore_or(explore, epsilon, n_actions, mt, pos, stream)
    if action >= 0:
        return action
    if not explore and row != EMPTY and policy[row] != EMPTY:
        return policy[row]
    return qlearning.greedy(q, row, mt, pos, stream)


@kernel(inline=True)
def act(
    policy: np.ndarray,
    row: int,
    explore: bool,
    epsilon: float,
    n_actions: int,
    mt: np.ndarray,
    pos: np.ndarray,
    stream: int,
) -> int:
    """Epsilon-greedy when ``explore``, else the greedy action of Eq. 2, in state ``row``
    (``EMPTY``: never updated), drawing from generator ``stream``."""
    action = qlearning.explore_or(explore, epsilon, n_actions, mt, pos, stream)
    if action < 0:
        action = EMPTY if row == EMPTY else policy[row]
    return mt19937.below(mt, pos, stream, n_actions) if action == EMPTY else action
