"""Fixed evaluation starts (``RunConfig.eval_starts``): N episode starts drawn once
from the run's seed, the same for every trial and algorithm, so that every evaluation
of every learner measures the same scenes.

The starts come from a generator of their own, through the domain's ``base_state``
and ``episode_start``; an evaluation's j-th episode starts from start j mod N with
each class's objects shuffled by a generator of the trial and episode, so which agent
stands where still varies between trials, and the trial's own generator draws nothing
for it.
"""

from __future__ import annotations

from moomdp.core.domain import Domain
from moomdp.core.formalism import State
from moomdp.core.seeding import generator

COMPONENT = "evaluation-starts"


class EvaluationStarts:
    """The ``count`` fixed starts of a run with seed ``seed``."""

    def __init__(self, domain: Domain, seed: int, count: int) -> None:
        rng = generator(seed, 0, COMPONENT)
        base = domain.base_state(rng)
        self.seed, self.starts = seed, [domain.episode_start(base, rng) for _ in range(count)]

    def start(self, trial: int, episode: int, place: int) -> State:
        """The start of episode ``episode`` of trial ``trial``, the ``place``-th of its
        evaluation: a fresh copy, its objects shuffled within each class."""
        rng = generator(self.seed, trial, f"{COMPONENT}-{episode}")
        state = {}
        for name, objects in self.starts[place % len(self.starts)].items():
            state[name] = [list(o) for o in objects]
            rng.shuffle(state[name])
        return state
