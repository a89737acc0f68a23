"""Joint actions that name the object a targeted action acts on: MAQL as a published
code keyed them (the ``maql-actions-by-object`` quirk).

A domain's targeted action (``Domain.targeted``: Goldmine's get_gold) acts on the
lowest-id object of a class that the agent's object ``acts_on`` (a piece on the miner's
cell). Under the quirk an agent's part of a joint action is one of ``radix`` labels:
its own actions ``0 .. plain - 1`` as they are, the targeted one among them meaning
"acting on nothing", and ``plain + o`` the targeted action on object o of the class.
The label of a joint action taken in s is read from s; the max and the argmax over a
state's joint actions count only those that fit it: a label ``plain + o`` only while
object o is one the agent acts on, the bare targeted action only while there is none.
The table's rows are sparse (:mod:`moomdp.learners.qtable`); an entry never updated
counts as 0. The functions the agents' kernels call are compiled on their own, not
inlined into them: only a run with the quirk reaches them, and inlined they would double
the kernels' compile time for every run.

``where`` is the tuple (target, plain, radix, agents, lo, hi): the targeted action, the
agent's actions, the labels per agent, the first column of the agents' objects (one
class, in agent order), and the columns of the targeted class's objects.
"""

from __future__ import annotations

import numpy as np

from moomdp.core import mt19937
from moomdp.core.compiled import kernel
from moomdp.learners.qlearning import explore_or
from moomdp.learners.qtable import ACTION, EMPTY, NEXT


@kernel(inline=True)
def own_label(objects: np.ndarray, i: int, agent: int, acts_on: np.ndarray, where: tuple) -> int:
    """The label of agent ``agent``'s targeted action in entry ``i``'s state."""
    target, plain, radix, agents, lo, hi = where
    own = objects[i, agents + agent]
    for o in range(lo, hi):
        if acts_on[own, objects[i, o]]:
            return plain + o - lo
    return target


@kernel
def labels(objects: np.ndarray, i: int, n_agents: int, acts_on: np.ndarray, where: tuple) -> int:
    """Every agent's targeted-action label in entry ``i``'s state, as one joint index."""
    radix = where[2]
    index = 0
    for k in range(n_agents):
        index = index * radix + own_label(objects, i, k, acts_on, where)
    return index


@kernel
def label_joint(joint: np.ndarray, j: int, targets: int, n_table: int, where: tuple) -> int:
    """The labelled index of the joint action ``joint[j]`` (each agent's own action)
    taken in a state whose targeted-action labels were ``targets`` (:func:`labels`)."""
    target, radix = where[0], where[2]
    index = 0
    place = n_table // radix
    for k in range(joint.shape[1]):
        part = joint[j, k]
        if part == target:
            part = targets // place % radix
        index = index * radix + part
        place //= radix
    return index


@kernel(inline=True)
def fits(objects: np.ndarray, i: int, n_agents: int, index: int, acts_on: np.ndarray, where: tuple) -> bool:
    """Whether labelled joint action ``index`` fits entry ``i``'s state."""
    target, plain, radix, agents, lo, hi = where
    for k in range(n_agents - 1, -1, -1):
        part = index % radix
        index //= radix
        if part >= plain:
            if not acts_on[objects[i, agents + k], objects[i, lo + part - plain]]:
                return False
        elif part == target and own_label(objects, i, k, acts_on, where) != target:
            return False
    return True


@kernel
def fit_max(
    head: np.ndarray,
    links: np.ndarray,
    values: np.ndarray,
    row: int,
    objects: np.ndarray,
    i: int,
    n_agents: int,
    acts_on: np.ndarray,
    where: tuple,
) -> float:
    """The max of Q over the joint actions that fit entry ``i``'s state, 0 for none stored."""
    best = 0.0
    if row != EMPTY:
        entry = head[row]
        while entry != EMPTY:
            if values[entry] > best and fits(objects, i, n_agents, links[entry, ACTION], acts_on, where):
                best = values[entry]
            entry = links[entry, NEXT]
    return best


@kernel(inline=True)
def fit_greedy(
    head: np.ndarray,
    links: np.ndarray,
    values: np.ndarray,
    row: int,
    objects: np.ndarray,
    i: int,
    n_agents: int,
    acts_on: np.ndarray,
    where: tuple,
    mt: np.ndarray,
    pos: np.ndarray,
    stream: int,
) -> int:
    """A fitting joint action of maximal value, ties drawn from generator ``stream``;
    at a maximum of 0 every fitting joint action ties, the ones never updated included."""
    best = fit_max(head, links, values, row, objects, i, n_agents, acts_on, where)
    if best == 0.0:
        return _any_fitting(objects, i, n_agents, acts_on, where, mt, pos, stream)
    ties = -_best_fitting(head, links, values, row, objects, i, n_agents, acts_on, where, best, -1)
    pick = 0 if ties == 1 else mt19937.below(mt, pos, stream, ties)
    return _best_fitting(head, links, values, row, objects, i, n_agents, acts_on, where, best, pick)


@kernel(inline=True)
def _best_fitting(
    head: np.ndarray,
    links: np.ndarray,
    values: np.ndarray,
    row: int,
    objects: np.ndarray,
    i: int,
    n_agents: int,
    acts_on: np.ndarray,
    where: tuple,
    best: float,
    nth: int,
) -> int:
    """The ``nth`` (from 0) fitting joint action of value ``best`` in the row, or minus
    how many there are when ``nth`` is -1 or past them."""
    found = 0
    entry = head[row]
    while entry != EMPTY:
        if values[entry] == best and fits(objects, i, n_agents, links[entry, ACTION], acts_on, where):
            if found == nth:
                return links[entry, ACTION]
            found += 1
        entry = links[entry, NEXT]
    return -found


@kernel
def act(
    head: np.ndarray,
    links: np.ndarray,
    values: np.ndarray,
    row: int,
    objects: np.ndarray,
    i: int,
    n_agents: int,
    acts_on: np.ndarray,
    where: tuple,
    explore: bool,
    epsilon: float,
    place: int,
    mt: np.ndarray,
    pos: np.ndarray,
    stream: int,
) -> int:
    """Epsilon-greedy when ``explore`` over the agent's own actions; the greedy action
    is its part (``place``) of a fitting joint action of maximal value, a label on an
    object being the targeted action itself."""
    target, plain, radix = where[0], where[1], where[2]
    action = explore_or(explore, epsilon, plain, mt, pos, stream)
    if action >= 0:
        return action
    part = fit_greedy(head, links, values, row, objects, i, n_agents, acts_on, where, mt, pos, stream)
    part = part // place % radix
    return target if part >= plain else part


@kernel(inline=True)
def _any_fitting(
    objects: np.ndarray,
    i: int,
    n_agents: int,
    acts_on: np.ndarray,
    where: tuple,
    mt: np.ndarray,
    pos: np.ndarray,
    stream: int,
) -> int:
    """A joint action drawn uniformly among those that fit entry ``i``'s state: per agent
    its other actions, and the targeted one on each object it acts on, or on nothing."""
    target, plain, radix, agents, lo, hi = where
    total = 1
    for k in range(n_agents):
        total *= plain - 1 + max(1, acted_on(objects, i, k, acts_on, where))
    draw = mt19937.below(mt, pos, stream, total)
    index = 0
    place = 1
    for k in range(n_agents - 1, -1, -1):
        n_on = acted_on(objects, i, k, acts_on, where)
        options = plain - 1 + max(1, n_on)
        c = draw % options
        draw //= options
        if c < plain - 1:
            part = c if c < target else c + 1
        elif n_on == 0:
            part = target
        else:
            part = plain + _nth_acted_on(objects, i, k, acts_on, where, c - (plain - 1))
        index += part * place
        place *= radix
    return index


@kernel(inline=True)
def acted_on(objects: np.ndarray, i: int, agent: int, acts_on: np.ndarray, where: tuple) -> int:
    """How many objects of the targeted class agent ``agent`` acts on in entry ``i``."""
    agents, lo, hi = where[3], where[4], where[5]
    own = objects[i, agents + agent]
    n = 0
    for o in range(lo, hi):
        if acts_on[own, objects[i, o]]:
            n += 1
    return n


@kernel(inline=True)
def _nth_acted_on(
    objects: np.ndarray, i: int, agent: int, acts_on: np.ndarray, where: tuple, nth: int
) -> int:
    """The id of the ``nth`` (from 0) object agent ``agent`` acts on, in id order."""
    agents, lo, hi = where[3], where[4], where[5]
    own = objects[i, agents + agent]
    for o in range(lo, hi):
        if acts_on[own, objects[i, o]]:
            if nth == 0:
                return o - lo
            nth -= 1
    return -1
