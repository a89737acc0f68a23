"""Goldmine, the paper's domain, as a registered domain (see ``rules`` for the MOO-MDP).

Miner i is agent ``miner-<i>``; every miner has the same actions; DOO-Q abstracts the
other miners and the gold. The compiled transition is ``coded``.
"""

from __future__ import annotations

import dataclasses
import random
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from moomdp.core.codec import StateCodec
from moomdp.core.domain import Agent, Domain, Reference
from moomdp.core.formalism import State
from moomdp.domains.goldmine.rules import PRESETS, SIDES, Goldmine, GoldmineSpec

if TYPE_CHECKING:
    from moomdp.domains.goldmine.coded import CodedGoldmine

__all__ = ["GoldmineDomain", "GoldmineParams", "Goldmine", "GoldmineSpec", "PRESETS", "QUIRKS"]

QUIRKS = (
    "fixed-start", "resume-after-evaluation", "maql-actions-by-object", "maql-learns-in-evaluations",
    "saql-updates-by-name",
)  # fmt: skip
"""The original code's departures that the ``quirks`` parameter can ask for: the domain's
``fixed-start`` and ``resume-after-evaluation``, and learners' quirks
(``moomdp.core.algorithms.QUIRKS``)."""
DOMAIN_QUIRKS = frozenset({"fixed-start", "resume-after-evaluation"})
EXAMPLE_START = {"miner": [[0, 1], [1, 3], [4, 1]], "gold": [[1, 0], [1, 4], [2, 0], [2, 2], [3, 3], [4, 2]]}
"""The original single-agent code's example state, where its every SAQL trial and
episode started (fixed-start)."""


@dataclass(frozen=True)
class GoldmineParams:
    """Goldmine's parameters."""

    preset: str = "paper"
    """Map: ``paper`` (4 inner walls, 5 actions) or ``bracis2016`` (3 walls, a noop)."""
    grid: int = 5
    """Side of the square grid (the preset's inner walls stay where they are)."""
    miners: int = 3
    """Miners, hence agents."""
    gold: int = 6
    """Gold pieces."""
    quirks: str = ""
    """The original code's departures to run, comma-separated: ``fixed-start`` (every
    trial and episode from one example state, never permuted),
    ``resume-after-evaluation`` (a learning episode after an evaluation episode starts
    where it stopped: after one cut by the cap, there; after one that reached the
    terminal state, there, so that it ends at once), ``maql-actions-by-object``
    (MAQL's GetGold keyed by the piece), ``maql-learns-in-evaluations``,
    ``saql-updates-by-name`` (SAQL over the applicable actions, each update to the first of
    the same name); see docs/experiment/original.md."""

    def __post_init__(self) -> None:
        if self.preset not in PRESETS:
            raise ValueError(f"preset must be one of {', '.join(PRESETS)}")
        unknown = set(self.quirk_names) - set(QUIRKS)
        if unknown:
            raise ValueError(f"quirks must be among {', '.join(QUIRKS)}, not {', '.join(sorted(unknown))}")
        if "fixed-start" in self.quirk_names and (self.grid, self.miners, self.gold) != (5, 3, 6):
            raise ValueError("fixed-start is a state of the 5x5 grid with 3 miners and 6 gold pieces")
        for name, low, high in (("grid", 5, 64), ("miners", 1, 64), ("gold", 1, 1024)):
            if not low <= getattr(self, name) <= high:
                raise ValueError(f"{name} must be between {low} and {high}")

    @property
    def quirk_names(self) -> tuple[str, ...]:
        return tuple(q for q in self.quirks.split(",") if q)


class GoldmineDomain(Domain):
    """Cooperative miners collecting gold on a walled grid (BRACIS 2016)."""

    name = "goldmine"
    Params = GoldmineParams
    reference = Reference("moomdp.data", "bracis2016_goldmine_summary.csv", "BRACIS 2016", (700, 1700, 5000))
    targeted = ("get_gold", "gold")
    """GetGold collects the lowest-id piece on the miner's cell."""

    def __init__(self, params: GoldmineParams = GoldmineParams(), gamma: float = 0.9) -> None:
        super().__init__(params, gamma)
        self.spec = dataclasses.replace(
            GoldmineSpec.preset(params.preset),
            width=params.grid,
            height=params.grid,
            miners=params.miners,
            gold=params.gold,
            gamma=gamma,
        )
        self.mdp = Goldmine(self.spec)
        self.classes = self.mdp.dynamic_classes
        self.counts = self.mdp.object_counts
        self.agents = tuple(Agent(f"miner-{i}", "miner", i, self.mdp.actions) for i in range(params.miners))
        self.abstracted = frozenset({"miner", "gold"})
        self.quirks = frozenset(params.quirk_names) - DOMAIN_QUIRKS
        self.fixed_start = "fixed-start" in params.quirk_names
        self.resumes_after_evaluation = "resume-after-evaluation" in params.quirk_names

    def base_state(self, rng: random.Random) -> State:
        if self.fixed_start:
            return {name: [list(o) for o in objs] for name, objs in EXAMPLE_START.items()}
        return self.mdp.base_state(rng)

    def episode_start(self, base: State, rng: random.Random) -> State:
        start = base if self.fixed_start else self.mdp.episode_start(base, rng)
        return {name: [list(o) for o in objs] for name, objs in start.items()}

    def step(self, state: State, joint: Sequence[int | None], rng: random.Random) -> float:
        return self.mdp.step(state, joint, rng)[0]

    def terminal(self, state: State) -> bool:
        return self.mdp.is_terminal(state)

    def render(self, state: State) -> list[str]:
        return self.mdp.render(state)

    def acts_on(self, agent: Agent, own: Sequence[int], other: Sequence[int]) -> bool:
        return tuple(own) == tuple(other)

    def available(self, agent: Agent, action: int, own: Sequence[int]) -> bool:
        """A move into a wall or the border is not available."""
        return action >= len(SIDES) or (*own, SIDES[action]) not in self.mdp.blocked

    def coded(self, codec: StateCodec) -> CodedGoldmine:
        # imported here: an agent node, which never steps the domain, then never
        # decorates its kernels before choosing how they are compiled
        from moomdp.domains.goldmine.coded import CodedGoldmine

        return CodedGoldmine(self.mdp, codec)
