"""The episode sequence of a trial: learning episodes with a greedy evaluation after
every ``eval_every`` of them."""

from __future__ import annotations

from dataclasses import dataclass

from moomdp.config import RunConfig


@dataclass(frozen=True)
class Episode:
    """One episode of a trial's schedule."""

    evaluation: bool
    """Greedy (no exploration, no learning) and capped."""
    learned: int
    """Learning episodes finished before this one starts."""
    cap: int
    """Step cap, 0 for none."""


def trial_schedule(config: RunConfig) -> tuple[Episode, ...]:
    """Every trial's episodes, in order; an episode's number is its index here."""
    episodes = []
    for n in range(1, config.episodes + 1):
        episodes.append(Episode(False, n - 1, config.learn_cap))
        if n % config.eval_every == 0:
            episodes.append(Episode(True, n, config.eval_cap))
    return tuple(episodes)
