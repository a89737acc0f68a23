"""The episode sequence of a trial: learning episodes with an evaluation of
``eval_episodes`` greedy episodes after every ``eval_every`` of them (and one before
the first, with ``eval_at_start``); with ``eval_early``, before the last of them."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from moomdp.core.config import RunConfig


@dataclass(frozen=True)
class Episode:
    """One episode of a trial's schedule."""

    evaluation: bool
    """Greedy (no exploration, no learning) and capped."""
    learned: int
    """Learning episodes finished before this one starts."""
    cap: int
    """Step cap, 0 for none."""
    place: int = 0
    """An evaluation episode's place in its evaluation, from 0 (0 for a learning one)."""
    last: bool = False
    """Whether this is its evaluation's last episode."""
    early: bool = False
    """Whether the evaluation runs before the last learning episode of its block."""

    @property
    def label(self) -> int:
        """The learning episodes an evaluation's row is labelled with: those of its block."""
        return self.learned + self.early


class TrialSchedule(Sequence[Episode]):
    """Every trial's episodes, in order; an episode's number is its index here.

    Computed per index rather than stored: a run of a billion episodes starts at once.
    """

    def __init__(self, config: RunConfig) -> None:
        self.episodes, self.every, self.per = config.episodes, config.eval_every, config.eval_episodes
        self.learn_cap, self.eval_cap = config.learn_cap, config.eval_cap
        self.lead = self.per if config.eval_at_start else 0  # the evaluation before any learning
        self.early = config.eval_early
        self.ahead = self.every - self.early  # a block's learning episodes before its evaluation
        self.length = self.lead + self.episodes + self.episodes // self.every * self.per

    def __len__(self) -> int:
        return self.length

    def __getitem__(self, index: int) -> Episode:  # type: ignore[override]
        if not 0 <= index < self.length:
            raise IndexError(index)
        if index < self.lead:
            return self._evaluation(0, index)
        # a block: ahead learning episodes, an evaluation of per episodes, the rest of
        # the block's every learning episodes (one with eval_early, else none)
        block, place = divmod(index - self.lead, self.every + self.per)
        if place < self.ahead:
            return Episode(False, block * self.every + place, self.learn_cap)
        if place < self.ahead + self.per:
            return self._evaluation(block * self.every + self.ahead, place - self.ahead, self.early)
        return Episode(False, block * self.every + place - self.per, self.learn_cap)

    def _evaluation(self, learned: int, place: int, early: bool = False) -> Episode:
        return Episode(True, learned, self.eval_cap, place, place == self.per - 1, early)


def trial_schedule(config: RunConfig) -> TrialSchedule:
    """The episodes of each of ``config``'s trials."""
    return TrialSchedule(config)
