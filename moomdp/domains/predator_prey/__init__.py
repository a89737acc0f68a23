"""Predator-Prey, the second domain of da Silva, Glatt and Costa's MOO-MDP journal
paper (IEEE Transactions on Cybernetics, 2019): predators that see only a window
around themselves hunt preys that wander.

Classes and attributes
    predator (agent): x, y
    prey: x, y, both -1 once captured (-2 for a step, see ``tcyb2018``)

Actions (every predator): north, south, west, east; the grid's border clamps a move.

One step
    1. every free prey moves north, south, west or east, uniformly at random from the
       trial's generator, in id order, clamped to the grid;
    2. every predator moves, in agent order, clamped;
    3. a free prey with a predator on its cell is captured (one predator is enough;
       one on a cell with two preys captures both) and leaves the grid.
    Nothing blocks: predators and preys may share cells. Every predator gets 1 per
    prey captured in the step. The episode ends when every prey is captured; there is
    no step cap of the domain's own.

Episode starts: every prey uniform over the cells, then every predator uniform,
drawn again while it stands on a prey.

What a predator sees (``sight``): not its own position, and every other object as its
offset (dx, dy) if both are within ``depth`` cells (a (2 depth + 1)² window), else
"unseen"; a captured prey is unseen. DOO-Q's κ lists the preys and then the other
predators, each class nearest first (Euclidean distance), unseen ones last.

The env server steps it compiled (``coded.py``), drawing what ``step`` draws in the
same order.

Presets
    ``clean``: as above; objects at the same distance are listed by their offsets,
    so κ keeps no identity.
    ``tcyb2018``: what the authors' code did (docs/predator_prey.md, A1-A6 and
    A10): the episode ends in the last capture's step only if the first
    predator stands on every prey captured in it, else one step later with reward 0
    (the preys captured then show as -2 for that step); objects at the same distance
    stay in id order; and the learners' departures of :data:`TCYB2018_QUIRKS`.
"""

from __future__ import annotations

import random
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from moomdp.core.codec import StateCodec
from moomdp.core.domain import UNSEEN_RANK, Agent, Domain, Reference
from moomdp.core.formalism import Attribute, ObjectClass, State

if TYPE_CHECKING:
    from moomdp.domains.predator_prey.coded import CodedPredatorPrey

MOVES = {"north": (0, 1), "south": (0, -1), "west": (-1, 0), "east": (1, 0)}
CAPTURED, LEAVING = -1, -2
PRESETS = ("clean", "tcyb2018")
TCYB2018_QUIRKS = (
    "first-visit-reward",  # A5
    "cache-on-prior-tie",  # A6
    "blind-moves-at-random",  # L1, A10
    "maql-first-agent-learns",  # A2
    "own-class-unseen-last",  # A4
)
"""The learners' departures of the authors' code (moomdp.core.algorithms.QUIRKS)."""


@dataclass(frozen=True)
class PredatorPreyParams:
    """Predator-Prey's parameters."""

    preset: str = "clean"
    """``clean`` (the domain as described) or ``tcyb2018`` (the authors' code: see the module docstring)."""
    grid: int = 10
    """Side of the square grid."""
    predators: int = 3
    """Predators, hence agents."""
    preys: int = 2
    """Preys to capture."""
    depth: int = 3
    """How many cells a predator sees in each direction."""

    def __post_init__(self) -> None:
        if self.preset not in PRESETS:
            raise ValueError(f"preset must be one of {', '.join(PRESETS)}")
        for name, low, high in (("grid", 2, 20), ("predators", 1, 6), ("preys", 1, 6), ("depth", 0, 20)):
            if not low <= getattr(self, name) <= high:
                raise ValueError(f"{name} must be between {low} and {high}")
        if (2 * self.depth + 1) ** 2 >= 2**15:
            raise ValueError("depth is too large")


class PredatorPrey(Domain):
    """Predators with a limited view capturing preys that move at random."""

    name = "predator-prey"
    Params = PredatorPreyParams
    partial = True
    joint_central = True
    """SAQL moves every predator each step, over the 64 joint actions, as the authors' did."""
    reference = Reference(
        "moomdp.data",
        "tcyb2019_predator_prey_summary.csv",
        "TCYB 2019",
        (500, 1000, 1500),
        (("dummy", "random"),),
    )
    """The authors' 250 trials, run as the tcyb2018 preset runs."""
    captured, leaving = (CAPTURED, CAPTURED), (LEAVING, LEAVING)
    """A captured prey's values, and those of one captured in a late episode's last step."""

    def __init__(self, params: PredatorPreyParams = PredatorPreyParams(), gamma: float = 0.9) -> None:
        super().__init__(params, gamma)
        cells = tuple(range(params.grid))
        off_grid = (LEAVING, CAPTURED, *cells)
        self.classes = (
            ObjectClass("predator", (Attribute("x", cells), Attribute("y", cells))),
            ObjectClass("prey", (Attribute("x", off_grid), Attribute("y", off_grid))),
        )
        self.counts = {"predator": params.predators, "prey": params.preys}
        self.agents = tuple(
            Agent(f"predator-{i}", "predator", i, tuple(MOVES)) for i in range(params.predators)
        )
        self.abstracted = frozenset({"predator", "prey"})
        self.late_terminal = self.ties_by_id = params.preset == "tcyb2018"
        self.quirks = frozenset(TCYB2018_QUIRKS if params.preset == "tcyb2018" else ())
        self.moves = tuple(MOVES.values())

    def base_state(self, rng: random.Random) -> State:
        return self.episode_start({}, rng)

    def episode_start(self, base: State, rng: random.Random) -> State:
        n = self.params.grid
        preys = [[rng.randrange(n), rng.randrange(n)] for _ in range(self.params.preys)]
        predators = []
        for _ in range(self.params.predators):
            cell = [rng.randrange(n), rng.randrange(n)]
            while cell in preys:
                cell = [rng.randrange(n), rng.randrange(n)]
            predators.append(cell)
        return {"predator": predators, "prey": preys}

    def step(self, state: State, joint: Sequence[int | None], rng: random.Random) -> float:
        preys, predators = state["prey"], state["predator"]
        for prey in preys:
            if prey[0] == LEAVING:
                prey[0] = prey[1] = CAPTURED
        for prey in preys:
            if prey[0] >= 0:
                self._move(prey, self.moves[rng.randrange(len(self.moves))])
        for predator, action in zip(predators, joint):
            if action is not None:
                self._move(predator, self.moves[action])
        captured = [prey for prey in preys if prey[0] >= 0 and prey in predators]
        # the authors' terminal test looked at the first predator only (A1)
        late = self.late_terminal and any(prey != predators[0] for prey in captured)
        last = len(captured) == sum(prey[0] >= 0 for prey in preys)
        for prey in captured:
            prey[0] = prey[1] = LEAVING if late and last else CAPTURED
        return float(len(captured))

    def _move(self, pos: list[int], delta: tuple[int, int]) -> None:
        top = self.params.grid - 1
        pos[0], pos[1] = min(max(pos[0] + delta[0], 0), top), min(max(pos[1] + delta[1], 0), top)

    def terminal(self, state: State) -> bool:
        return all(prey[0] == CAPTURED for prey in state["prey"])

    def sight(self, agent: Agent, own: Sequence[int], cls: str, other: Sequence[int]) -> tuple[int, int]:
        d = self.params.depth
        unseen = (2 * d + 1) ** 2
        if other[0] < 0:
            return unseen, UNSEEN_RANK
        dx, dy = other[0] - own[0], other[1] - own[1]
        if abs(dx) > d or abs(dy) > d:
            return unseen, UNSEEN_RANK
        return (dx + d) * (2 * d + 1) + dy + d, dx * dx + dy * dy

    def coded(self, codec: StateCodec) -> CodedPredatorPrey:
        # imported here, as Goldmine's: an agent node never decorates a kernel it does not run
        from moomdp.domains.predator_prey.coded import CodedPredatorPrey

        return CodedPredatorPrey(self, codec)

    def render(self, state: State) -> list[str]:
        """The grid, north at the top: a predator's number, P a prey."""
        marks: dict[tuple[int, int], str] = {}
        for i, (x, y) in enumerate(state["predator"]):
            marks[x, y] = marks.get((x, y), "") + str(i)
        for x, y in state["prey"]:
            if x >= 0:
                marks[x, y] = marks.get((x, y), "") + "P"
        n = self.params.grid
        return [" ".join(marks.get((x, y), ".").ljust(2) for x in range(n)) for y in range(n - 1, -1, -1)]
