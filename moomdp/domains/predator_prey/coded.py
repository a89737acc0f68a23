"""The Predator-Prey transition on coded states, compiled: the step of
:meth:`PredatorPrey.step <moomdp.domains.predator_prey.PredatorPrey.step>`, drawing
the preys' moves from the trials' generators as it does and in the same order, so the
two paths give the same trials (``check_domain`` compares them transition by
transition, draws included). The moves come from the domain's own ``_move``,
tabulated per code."""

from __future__ import annotations

import numpy as np

from moomdp.core import mt19937
from moomdp.core.codec import StateCodec
from moomdp.core.compiled import kernel
from moomdp.core.domain import DOES_NOT_ACT, Domain
from moomdp.core.protocol import RUNNING


class CodedPredatorPrey:
    """The coded step and its tables, over each class's codes."""

    draws = True

    def __init__(self, domain: Domain, codec: StateCodec) -> None:
        """``domain``: a PredatorPrey."""
        n, moves = domain.params.grid, domain.moves

        def table(cls: str) -> tuple[np.ndarray, np.ndarray]:
            """Per code: the code after each move, and the cell (-1 off the grid)."""
            codes, values = codec.codes[cls], codec.values[cls]
            after = np.zeros((len(values), len(moves)), np.int64)
            cell = np.full(len(values), -1, np.int64)
            for code, (x, y) in enumerate(values):
                if x >= 0 and y >= 0:
                    cell[code] = x * n + y
                    for m, delta in enumerate(moves):
                        pos = [x, y]
                        domain._move(pos, delta)
                        after[code, m] = codes[tuple(pos)]
            return after, cell

        predator_after, predator_cell = table("predator")
        prey_after, prey_cell = table("prey")
        captured = codec.codes["prey"][domain.captured]
        leaving = codec.codes["prey"][domain.leaving]
        late_terminal = bool(domain.late_terminal)
        self.tables = (predator_after, predator_cell, prey_after, prey_cell, captured, leaving, late_terminal)
        self.kernel = step_all


@kernel
def step_all(slots, joint, done, objects, out_reward, out_terminal, mt, pos, tables):  # fmt: skip
    """See :class:`moomdp.core.domain.CodedDynamics`."""
    predators, preys = objects
    predator_after, predator_cell, prey_after, prey_cell, captured, leaving, late_terminal = tables
    n_moves = prey_after.shape[1]
    for i in range(len(slots)):
        s = slots[i]
        if done[s] != RUNNING:
            continue
        for p in range(preys.shape[1]):
            if preys[s, p] == leaving:
                preys[s, p] = captured
        for p in range(preys.shape[1]):
            if prey_cell[preys[s, p]] >= 0:
                preys[s, p] = prey_after[preys[s, p], mt19937.below(mt, pos, s, n_moves)]
        for a in range(predators.shape[1]):
            if joint[i, a] != DOES_NOT_ACT:
                predators[s, a] = predator_after[predators[s, a], joint[i, a]]
        free = caught = 0
        late = False
        for p in range(preys.shape[1]):
            cell = prey_cell[preys[s, p]]
            if cell < 0:
                continue
            free += 1
            for a in range(predators.shape[1]):
                if predator_cell[predators[s, a]] == cell:
                    caught += 1
                    late |= late_terminal and predator_cell[predators[s, 0]] != cell
                    break
        gone = leaving if late and caught == free else captured
        ends = True
        for p in range(preys.shape[1]):
            cell = prey_cell[preys[s, p]]
            if cell >= 0:
                for a in range(predators.shape[1]):
                    if predator_cell[predators[s, a]] == cell:
                        preys[s, p] = gone
                        break
            ends &= preys[s, p] == captured
        out_reward[i] = caught
        out_terminal[i] = ends
