"""The episode sequence of a trial: learning episodes with a greedy evaluation after
every ``eval_every`` of them."""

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


class TrialSchedule(Sequence[Episode]):
    """Every trial's episodes, in order; an episode's number is its index here.

    Computed per index rather than stored: a run of a billion episodes starts at once.
    """

    def __init__(self, config: RunConfig) -> None:
        self.episodes, self.every = config.episodes, config.eval_every
        self.learn_cap, self.eval_cap = config.learn_cap, config.eval_cap
        self.length = self.episodes + self.episodes // self.every

    def __len__(self) -> int:
        return self.length

    def __getitem__(self, index: int) -> Episode:  # type: ignore[override]
        if not 0 <= index < self.length:
            raise IndexError(index)
        block, place = divmod(index, self.every + 1)  # a block: every learning episodes, one evaluation
        if place == self.every:
            return Episode(True, (block + 1) * self.every, self.eval_cap)
        return Episode(False, block * self.every + place, self.learn_cap)


def trial_schedule(config: RunConfig) -> TrialSchedule:
    """The episodes of each of ``config``'s trials."""
    return TrialSchedule(config)
