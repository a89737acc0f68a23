"""Pursuit: two predators of different kinds corner a prey that moves by itself.

A small domain with what Goldmine lacks: heterogeneous agents, an object that nature
moves, and a rule that fires with probability below 1.

Classes and attributes
    hunter (agent): x, y
    leaper (agent): x, y
    prey: x, y, both -1 once caught

Actions
    hunter-0: north, south, east, west, stay (one cell; the border clamps)
    leaper-0: leap_north, leap_south, leap_east, leap_west (two cells, which works
    with probability ``leap_prob``; otherwise it stays), the four diagonal steps
    north_east, north_west, south_east, south_west, and stay

Dynamics, in this order each step
    1. the hunter moves, then the leaper (agent order);
    2. every prey with both predators within one cell (Manhattan distance) is caught;
    3. nature: every prey still free moves north, south, east, west or stays,
       uniformly at random from the trial's generator, unless the move would put it
       on a predator's cell or off the grid.

Reward: 10 per prey caught in the step. The episode ends when every prey is caught.
Each episode starts from fresh random cells (predators and free preys apart, no prey
caught at the start). DOO-Q abstracts the preys' identities.
"""

from __future__ import annotations

import random
from collections.abc import Sequence
from dataclasses import dataclass

from moomdp.core.domain import Agent, Domain
from moomdp.core.formalism import Attribute, ObjectClass, State

MOVES = {"north": (0, 1), "south": (0, -1), "east": (1, 0), "west": (-1, 0), "stay": (0, 0)}
LEAPS = {f"leap_{d}": (2 * dx, 2 * dy) for d, (dx, dy) in MOVES.items() if d != "stay"}
DIAGONALS = {"north_east": (1, 1), "north_west": (-1, 1), "south_east": (1, -1), "south_west": (-1, -1)}
PREY_MOVES = tuple(MOVES.values())
CAUGHT = [-1, -1]
REWARD = 10.0


@dataclass(frozen=True)
class PursuitParams:
    """Pursuit's parameters."""

    grid: int = 5
    """Side of the square grid."""
    preys: int = 1
    """Preys to catch."""
    leap_prob: float = 0.8
    """Probability that a leap works."""

    def __post_init__(self) -> None:
        if not 3 <= self.grid <= 32:
            raise ValueError("grid must be between 3 and 32")
        if not 1 <= self.preys <= 8 or self.preys > self.grid**2 - 2:
            raise ValueError("preys must be between 1 and 8, and fit beside the predators")
        if not 0.0 <= self.leap_prob <= 1.0:
            raise ValueError("leap-prob must be in [0, 1]")


class Pursuit(Domain):
    """A hunter and a leaper catching preys that wander."""

    name = "pursuit"
    Params = PursuitParams

    def __init__(self, params: PursuitParams = PursuitParams(), gamma: float = 0.9) -> None:
        super().__init__(params, gamma)
        cells = tuple(range(params.grid))
        here = (Attribute("x", cells), Attribute("y", cells))
        self.classes = (
            ObjectClass("hunter", here),
            ObjectClass("leaper", here),
            ObjectClass("prey", (Attribute("x", (-1, *cells)), Attribute("y", (-1, *cells)))),
        )
        self.counts = {"hunter": 1, "leaper": 1, "prey": params.preys}
        self.hunter_moves = tuple(MOVES.values())
        self.leaper_moves = (*LEAPS.values(), *DIAGONALS.values(), MOVES["stay"])
        self.agents = (
            Agent("hunter-0", "hunter", 0, tuple(MOVES)),
            Agent("leaper-0", "leaper", 0, (*LEAPS, *DIAGONALS, "stay")),
        )
        self.abstracted = frozenset({"prey"})

    def _cell(self, rng: random.Random) -> list[int]:
        c = rng.randrange(self.params.grid**2)
        return [c % self.params.grid, c // self.params.grid]

    def base_state(self, rng: random.Random) -> State:
        return self._draw(rng)

    def episode_start(self, base: State, rng: random.Random) -> State:
        return self._draw(rng)

    def _draw(self, rng: random.Random) -> State:
        """Every object on a cell of its own, no prey catchable yet."""
        while True:
            cells = [self._cell(rng) for _ in range(2 + self.params.preys)]
            state = {"hunter": [cells[0]], "leaper": [cells[1]], "prey": cells[2:]}
            if len({tuple(c) for c in cells}) == len(cells) and not self._catchable(state):
                return state

    def _clamp(self, v: int) -> int:
        return min(max(v, 0), self.params.grid - 1)

    def _catchable(self, state: State) -> list[int]:
        """The preys with both predators within one cell."""
        predators = (state["hunter"][0], state["leaper"][0])
        return [
            i
            for i, prey in enumerate(state["prey"])
            if prey != CAUGHT and all(abs(p[0] - prey[0]) + abs(p[1] - prey[1]) <= 1 for p in predators)
        ]

    def step(self, state: State, joint: Sequence[int | None], rng: random.Random) -> float:
        hunter, leaper = joint
        if hunter is not None:
            self._move(state["hunter"][0], self.hunter_moves[hunter])
        if leaper is not None and not (leaper < len(LEAPS) and rng.random() >= self.params.leap_prob):
            self._move(state["leaper"][0], self.leaper_moves[leaper])
        caught = self._catchable(state)
        for i in caught:
            state["prey"][i] = list(CAUGHT)
        taken = {tuple(state["hunter"][0]), tuple(state["leaper"][0])}
        for prey in state["prey"]:
            if prey == CAUGHT:
                continue
            dx, dy = PREY_MOVES[rng.randrange(len(PREY_MOVES))]
            x, y = prey[0] + dx, prey[1] + dy
            if self._clamp(x) == x and self._clamp(y) == y and (x, y) not in taken:
                prey[0], prey[1] = x, y
        return REWARD * len(caught)

    def _move(self, pos: list[int], delta: tuple[int, int]) -> None:
        pos[0], pos[1] = self._clamp(pos[0] + delta[0]), self._clamp(pos[1] + delta[1])

    def terminal(self, state: State) -> bool:
        return all(prey == CAUGHT for prey in state["prey"])

    def render(self, state: State) -> list[str]:
        """The grid, north at the top: H the hunter, L the leaper, P a prey."""
        marks = {tuple(state["hunter"][0]): "H"}
        marks[tuple(state["leaper"][0])] = marks.get(tuple(state["leaper"][0]), "") + "L"
        for prey in state["prey"]:
            marks[tuple(prey)] = marks.get(tuple(prey), "") + "P"
        n = self.params.grid
        return [" ".join(marks.get((x, y), ".").ljust(2) for x in range(n)) for y in range(n - 1, -1, -1)]
