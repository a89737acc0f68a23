"""Goldmine: cooperative miners collecting gold on a walled grid (BRACIS 2016).

Classes and attributes
    miner (agent class): x, y                  -- the grid cell
    gold: x, y, both -1 once collected         -- a collected piece has no position
    wall (static): x, y, pos in {N, S, E, W}   -- a wall on one side of a cell

Actions (per miner)
    0 North (+y), 1 South, 2 East (+x), 3 West, 4 GetGold, and 5 Noop in the
    ``bracis2016`` preset (the original code gave every multiagent learner a noop).

Dynamics (rules, applied one miner after another in agent order)
    move_d:   not touch_d(m)  ->  m moves one cell in direction d
    hit_d:    touch_d(m)      ->  m stays; counts one wall hit
    get_gold: on(m, g)        ->  the lowest-id piece on m's cell is collected
    Miners never block each other. A wall blocks its edge from both sides and the
    border is walled. A miner whose GetGold comes after another's on the same single
    piece finds nothing and nothing happens.

Reward (Eq. 10, the same for every miner)
    r = 100 * n_gold * gamma ** (2 * n_pairs + 1.5 * n_wall), where n_gold is the
    pieces collected this step, n_pairs the pairs of miners sharing a cell in s' and
    n_wall the moves blocked this step. The episode ends when all gold is collected.

Initial states
    Trial i draws a base state from its own generator: every miner and every gold
    piece uniform over the cells, overlaps allowed. Each episode starts from the base
    state with positions permuted within each class by a uniformly random cyclic
    permutation (Sattolo's shuffle, as the original code did: for 3 miners always a
    3-cycle).

Presets
    ``paper``: 4 inner walls (1,1,S), (1,3,N), (2,3,N), (3,1,N); 5 actions.
    ``bracis2016``: what the original code ran: its fourth wall was dropped (a name
    clash), so 3 inner walls, and 6 actions (noop).
"""

from __future__ import annotations

import random
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from itertools import combinations
from typing import TypeVar

from moomdp.core.formalism import MOOMDP, Attribute, ObjectClass, Rule, State

T = TypeVar("T")

NORTH, SOUTH, EAST, WEST, GET_GOLD, NOOP = range(6)
ACTION_NAMES = ("north", "south", "east", "west", "get_gold", "noop")
SIDES = "NSEW"
_STEP = {"N": (0, 1), "S": (0, -1), "E": (1, 0), "W": (-1, 0)}
_OPPOSITE = {"N": "S", "S": "N", "E": "W", "W": "E"}

PAPER_WALLS = ((1, 1, "S"), (1, 3, "N"), (2, 3, "N"), (3, 1, "N"))
PRESETS = ("paper", "bracis2016")


@dataclass(frozen=True)
class GoldmineSpec:
    """The size and layout of one Goldmine map."""

    width: int = 5
    height: int = 5
    miners: int = 3
    gold: int = 6
    inner_walls: tuple[tuple[int, int, str], ...] = PAPER_WALLS
    noop: bool = False
    gamma: float = 0.9

    @classmethod
    def preset(cls, name: str) -> GoldmineSpec:
        """The ``paper`` or ``bracis2016`` map (see the module docstring)."""
        if name == "paper":
            return cls()
        if name == "bracis2016":
            return cls(inner_walls=PAPER_WALLS[:3], noop=True)
        raise ValueError(f"unknown preset {name!r} (choose from {', '.join(PRESETS)})")

    @property
    def n_actions(self) -> int:
        return 6 if self.noop else 5

    @property
    def cells(self) -> int:
        return self.width * self.height


class Goldmine(MOOMDP):
    """The Goldmine MOO-MDP for one :class:`GoldmineSpec`."""

    def __init__(self, spec: GoldmineSpec = GoldmineSpec()) -> None:
        self.spec = spec
        xs, ys = tuple(range(spec.width)), tuple(range(spec.height))
        none = (-1,)
        miner = ObjectClass("miner", (Attribute("x", xs), Attribute("y", ys)))
        gold = ObjectClass("gold", (Attribute("x", none + xs), Attribute("y", none + ys)))
        wall = ObjectClass(
            "wall",
            (Attribute("x", xs), Attribute("y", ys), Attribute("pos", tuple(range(4)))),
            static=True,
        )
        walls = self._walls(spec)
        # touch_d(m) is "some wall object lies on the edge in direction d of m's cell";
        # the set of blocked (x, y, side) edges answers it without scanning all walls.
        blocked = set()
        for x, y, side in walls:
            blocked.add((x, y, side))
            dx, dy = _STEP[side]
            blocked.add((x + dx, y + dy, _OPPOSITE[side]))

        def touch(side: str):
            def term(s: State, m: int) -> bool:
                x, y = s["miner"][m]
                return (x, y, side) in blocked

            term.__name__ = f"touch_{side}"
            return term

        def move(side: str):
            dx, dy = _STEP[side]

            def effect(s: State, m: int) -> None:
                pos = s["miner"][m]
                pos[0] += dx
                pos[1] += dy

            return effect

        def hit(s: State, m: int) -> str:
            return "wall"

        def on_gold(s: State, m: int) -> bool:
            return s["miner"][m] in s["gold"]

        def collect(s: State, m: int) -> str:
            piece = s["gold"][s["gold"].index(s["miner"][m])]
            piece[0] = piece[1] = -1
            return "gold"

        self.blocked = frozenset(blocked)
        """The (x, y, side) edges a move cannot cross: walls and the border."""
        rules = []
        for action, side in zip((NORTH, SOUTH, EAST, WEST), SIDES):
            term = touch(side)
            rules.append(Rule(f"move_{side}", action, ((term, False),), move(side)))
            rules.append(Rule(f"hit_{side}", action, ((term, True),), hit))
        rules.append(Rule("get_gold", GET_GOLD, ((on_gold, True),), collect))

        super().__init__(
            classes=(miner, gold, wall),
            agent_class="miner",
            static_objects={"wall": [[x, y, SIDES.index(side)] for x, y, side in walls]},
            actions=ACTION_NAMES[: spec.n_actions],
            rules=tuple(rules),
            reward=self._reward,
            terminal=self.is_terminal,
        )

    @staticmethod
    def _walls(spec: GoldmineSpec) -> list[tuple[int, int, str]]:
        border = [(x, spec.height - 1, "N") for x in range(spec.width)]
        border += [(x, 0, "S") for x in range(spec.width)]
        border += [(spec.width - 1, y, "E") for y in range(spec.height)]
        border += [(0, y, "W") for y in range(spec.height)]
        for x, y, side in spec.inner_walls:
            if not (0 <= x < spec.width and 0 <= y < spec.height and side in SIDES):
                raise ValueError(f"wall {(x, y, side)} is not on the {spec.width}x{spec.height} grid")
        return border + list(spec.inner_walls)

    def _reward(self, joint_action: Sequence[int], next_state: State, events: Counter) -> float:
        n_gold = events["gold"]
        if n_gold == 0:
            return 0.0
        cells = [tuple(m) for m in next_state["miner"]]
        return self.reward_value(n_gold, sum(a == b for a, b in combinations(cells, 2)), events["wall"])

    def reward_value(self, n_gold: int, n_pairs: int, n_wall: int) -> float:
        """Eq. 10 from its three counts."""
        return 100.0 * n_gold * self.spec.gamma ** (2 * n_pairs + 1.5 * n_wall)

    @property
    def object_counts(self) -> dict[str, int]:
        """The number of objects of each dynamic class."""
        return {"miner": self.spec.miners, "gold": self.spec.gold}

    @staticmethod
    def is_terminal(state: State) -> bool:
        return all(g[0] < 0 for g in state["gold"])

    def base_state(self, rng: random.Random) -> State:
        """A trial's base state: every miner, then every gold piece, uniform over cells."""
        spec = self.spec

        def cell() -> list[int]:
            c = rng.randrange(spec.cells)
            return [c % spec.width, c // spec.width]

        return {
            "miner": [cell() for _ in range(spec.miners)],
            "gold": [cell() for _ in range(spec.gold)],
        }

    @staticmethod
    def episode_start(base: Mapping[str, Sequence[T]], rng: random.Random) -> dict[str, list[T]]:
        """The base state with positions permuted within each class (Sattolo); the
        objects themselves (codes, or attribute lists) are not copied."""
        start = {}
        for name in ("miner", "gold"):
            objs = list(base[name])
            for i in range(len(objs) - 1, 0, -1):
                j = rng.randrange(i)
                objs[i], objs[j] = objs[j], objs[i]
            start[name] = objs
        return start

    def render(self, state: State) -> list[str]:
        """The grid as text rows, north at the top: miners as digits, gold as ``*``."""
        spec = self.spec
        rows = []
        for y in range(spec.height - 1, -1, -1):
            cells = []
            for x in range(spec.width):
                miners = [str(i) for i, m in enumerate(state["miner"]) if tuple(m) == (x, y)]
                gold = sum(tuple(g) == (x, y) for g in state["gold"])
                cells.append(("".join(miners) + "*" * gold or ".").ljust(4)[:4])
            rows.append(" ".join(cells))
        return rows
