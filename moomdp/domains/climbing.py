"""The climbing game (Claus & Boutilier 1998) as a one-state repeated game.

Two players each pick one of three actions once per episode; both receive

    +-----+-----+-----+-----+
    |     | b0  | b1  | b2  |
    | a0  | 11  | -k  |  0  |
    | a1  | -k  |  7  |  6  |
    | a2  |  0  |  0  |  5  |
    +-----+-----+-----+-----+

plus k (``penalty``, 30 in the original), so that no reward is negative, as DOO-Q's
optimistic update requires. The optimum (a0, b0) sits next to the two penalties, so
independent Q-learners, who average over the other's exploration, settle on a safer
joint action; DOO-Q's optimistic update and policy cache find the optimum.

Classes: ``player`` (the agents), one attribute ``played`` (0 at the start, 1 once
the round is played: the terminal state). Agents ``player-0`` and ``player-1``.
"""

from __future__ import annotations

import random
from collections.abc import Sequence
from dataclasses import dataclass

from moomdp.core.domain import Agent, Domain
from moomdp.core.formalism import Attribute, ObjectClass, State

PAYOFF = ((11, None, 0), (None, 7, 6), (0, 0, 5))
"""Rows: player 0's action, columns: player 1's; None is the penalty -k."""


@dataclass(frozen=True)
class ClimbingParams:
    """The climbing game's parameter."""

    penalty: int = 30
    """k: the payoff of a mismatch next to the optimum is -k (before the shift by k)."""

    def __post_init__(self) -> None:
        if not 0 <= self.penalty <= 10_000:
            raise ValueError("penalty must be between 0 and 10000")


class ClimbingGame(Domain):
    """Two players, three actions, one round per episode."""

    name = "climbing"
    Params = ClimbingParams
    algorithms = ("dooq", "dql", "iql", "maql", "random")  # every player acts every round: no SAQL

    def __init__(self, params: ClimbingParams = ClimbingParams(), gamma: float = 0.9) -> None:
        super().__init__(params, gamma)
        self.classes = (ObjectClass("player", (Attribute("played", (0, 1)),)),)
        self.counts = {"player": 2}
        self.agents = tuple(Agent(f"player-{i}", "player", i, ("a0", "a1", "a2")) for i in range(2))
        self.abstracted = frozenset()

    def payoff(self, a: int, b: int) -> float:
        """Both players' reward for the joint action (a, b), shifted by the penalty."""
        value = PAYOFF[a][b]
        return float((-self.params.penalty if value is None else value) + self.params.penalty)

    def base_state(self, rng: random.Random) -> State:
        return {"player": [[0], [0]]}

    def episode_start(self, base: State, rng: random.Random) -> State:
        return {"player": [[0], [0]]}

    def step(self, state: State, joint: Sequence[int | None], rng: random.Random) -> float:
        for player in state["player"]:
            player[0] = 1
        a, b = joint
        return self.payoff(a, b)

    def terminal(self, state: State) -> bool:
        return all(p[0] == 1 for p in state["player"])

    def render(self, state: State) -> list[str]:
        return ["round played" if self.terminal(state) else "round to play"]
