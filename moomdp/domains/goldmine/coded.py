"""The Goldmine transition on coded states, compiled from the domain's rules.

The env server keeps every trial's state as the object codes it sends
(:mod:`moomdp.core.codec`) and steps all the trials of a tick in one compiled call of
table lookups instead of running the rule engine over attribute lists. Moves and
wall hits are not restated: they come from running the domain's own rules once per
(cell, action) at construction, and the rewards from ``Goldmine.reward_value``
(Eq. 10) for every count of pieces, shared cells and wall hits. Collection, the one
rule that involves two classes, is written out here (the lowest-id piece on the
miner's cell). ``tests/test_goldmine.py`` checks the result against the rules on
random states, transition by transition.
"""

from __future__ import annotations

import numpy as np

from moomdp.core.codec import StateCodec
from moomdp.core.compiled import kernel
from moomdp.core.domain import DOES_NOT_ACT
from moomdp.core.protocol import RUNNING
from moomdp.domains.goldmine.rules import GET_GOLD, Goldmine


class CodedGoldmine:
    """The coded step and its tables; the objects are the miners' and the pieces' codes."""

    draws = False

    def __init__(self, domain: Goldmine, codec: StateCodec) -> None:
        if any(rule.prob < 1 for rule in domain.rules):  # the tables hold one outcome per move
            raise ValueError("the coded Goldmine step has no rules with probability below 1")
        spec = domain.spec
        miner_codes, gold_codes = codec.codes["miner"], codec.codes["gold"]
        cells = codec.values["miner"]
        next_cell = np.zeros((len(cells), spec.n_actions), np.int64)  # [cell code, action]
        hits = np.zeros((len(cells), spec.n_actions), np.int64)
        for cell, xy in enumerate(cells):
            for action in range(spec.n_actions):
                state = {"miner": [list(xy)], "gold": []}
                _, events = domain.step(state, [action])
                next_cell[cell, action] = miner_codes[tuple(state["miner"][0])]
                hits[cell, action] = events["wall"]
        gold_here = np.array([gold_codes[xy] for xy in cells], np.int64)
        collected = gold_codes[(-1, -1)]
        m = spec.miners
        rewards = np.array(
            [
                [[domain.reward_value(n, pairs, walls) for walls in range(m + 1)] for pairs in range(m * m)]
                for n in range(m + 1)
            ]
        )  # [pieces, pairs of miners sharing a cell, wall hits]
        self.tables = (next_cell, hits, gold_here, collected, rewards)
        self.kernel = step_all


@kernel
def step_all(slots, joint, done, objects, out_reward, out_terminal, mt, pos, tables):  # fmt: skip
    """See :class:`moomdp.core.domain.CodedDynamics`; draws nothing."""
    miners, gold = objects
    next_cell, hits, gold_here, collected, rewards = tables
    for i in range(len(slots)):
        s = slots[i]
        if done[s] != RUNNING:
            continue
        out_reward[i] = step(miners[s], gold[s], joint[i], next_cell, hits, gold_here, collected, rewards)
        out_terminal[i] = terminal(gold[s], collected)


@kernel(inline=True)
def step(miners, gold, joint, next_cell, hits, gold_here, collected, rewards) -> float:  # fmt: skip
    """Apply ``joint`` (a move per miner, or ``DOES_NOT_ACT``) in place, miner after
    miner in agent order as the rules do; return the reward."""
    walls = taken = 0
    for i in range(len(joint)):
        action = joint[i]
        if action == DOES_NOT_ACT:
            continue
        cell = miners[i]
        if action == GET_GOLD:
            piece = gold_here[cell]
            for j in range(len(gold)):
                if gold[j] == piece:
                    gold[j] = collected
                    taken += 1
                    break
        else:
            walls += hits[cell, action]
            miners[i] = next_cell[cell, action]
    if not taken:
        return 0.0
    pairs = 0
    for i in range(len(miners)):
        for j in range(i + 1, len(miners)):
            pairs += miners[i] == miners[j]
    return rewards[taken, pairs, walls]


@kernel(inline=True)
def terminal(gold: np.ndarray, collected: int) -> bool:
    """Whether every piece is collected."""
    for g in gold:
        if g != collected:
            return False
    return True
