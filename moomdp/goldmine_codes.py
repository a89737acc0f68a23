"""The Goldmine transition on coded states, compiled from the domain's rules.

The env server keeps each trial's state as the object codes it sends
(:mod:`moomdp.codec`) and steps it with table lookups instead of running the rule
engine over attribute lists. Moves and wall hits are not restated: they come from
running the domain's own rules once per (cell, action) at construction. Collection,
the one rule that involves two classes, is written out here (the lowest-id piece on
the miner's cell), and the reward is ``Goldmine.reward_value`` (Eq. 10).
``tests/test_goldmine.py`` checks the result against the rules on random states,
transition by transition.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import combinations

from moomdp.codec import StateCodec
from moomdp.goldmine import GET_GOLD, Goldmine


class CodedGoldmine:
    """Steps a coded Goldmine state: ``miner`` and ``gold``, lists of codes in id order."""

    def __init__(self, domain: Goldmine, codec: StateCodec) -> None:
        miner_codes, gold_codes = codec.codes["miner"], codec.codes["gold"]
        self.next_cell: list[list[int]] = []  # [cell code][action]
        self.hits: list[list[int]] = []
        for cell in codec.values["miner"]:
            moves, hits = [], []
            for action in range(domain.spec.n_actions):
                state = {"miner": [list(cell)], "gold": []}
                _, events = domain.step(state, [action])
                moves.append(miner_codes[tuple(state["miner"][0])])
                hits.append(events["wall"])
            self.next_cell.append(moves)
            self.hits.append(hits)
        self.gold_here = [gold_codes[cell] for cell in codec.values["miner"]]
        self.collected = gold_codes[(-1, -1)]
        self.reward_value = domain.reward_value

    def step(self, miner: list[int], gold: list[int], joint_action: Sequence[int | None]) -> float:
        """Apply ``joint_action`` (None: the miner does not act) in place, miner after
        miner in agent order as the rules do; return the reward."""
        walls = taken = 0
        for i, action in enumerate(joint_action):
            if action is None:
                continue
            cell = miner[i]
            if action == GET_GOLD:
                piece = self.gold_here[cell]
                if piece in gold:
                    gold[gold.index(piece)] = self.collected
                    taken += 1
            else:
                walls += self.hits[cell][action]
                miner[i] = self.next_cell[cell][action]
        if not taken:
            return 0.0
        return self.reward_value(taken, sum(a == b for a, b in combinations(miner, 2)), walls)

    def terminal(self, gold: list[int]) -> bool:
        """Whether every piece is collected."""
        return all(g == self.collected for g in gold)
