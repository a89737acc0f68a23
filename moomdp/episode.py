"""One trial's environment: its generator, base state and the episode in progress.

The concrete states of every trial live side by side in one batch (a row per trial),
so the env server steps all trials in flight with one call of the rule engine.
"""

from __future__ import annotations

from moomdp.formalism import BatchState
from moomdp.goldmine import Goldmine
from moomdp.protocol import RUNNING, TERMINAL, TRUNCATED
from moomdp.seeding import generator


class TrialEnvironment:
    """Runs the episodes of trial ``trial`` in the order the orchestrator asks for them;
    its concrete state is row ``slot`` of ``batch``.

    The generator ``(seed, trial, "env")`` draws the base state first, then one
    permutation per episode, so the states depend only on the episode sequence.
    """

    def __init__(self, domain: Goldmine, seed: int, trial: int, batch: BatchState, slot: int) -> None:
        self.domain = domain
        self.trial = trial
        self.batch = batch
        self.slot = slot
        self.rng = generator(seed, trial, "env")
        self.base = domain.base_state(self.rng)
        self.episode = -1
        self.evaluation = False
        self.cap = 0
        self.step = 0
        self.reward = 0.0
        self.ret = 0.0
        self.discounted = 0.0
        self.done = TERMINAL

    def snapshot(self) -> dict:
        """Between episodes: which one was last, and the generator."""
        return {"episode": self.episode, "rng": self.rng.getstate()}

    def restore(self, snap: dict) -> None:
        self.episode = snap["episode"]
        self.rng.setstate(snap["rng"])
        self.done = TERMINAL

    def start(self, episode: int, evaluation: bool, cap: int) -> None:
        """Begin episode ``episode`` (0 means no step cap)."""
        if episode != self.episode + 1 or self.done == RUNNING:
            raise ValueError(f"trial {self.trial}: episode {episode} does not follow {self.episode}")
        self.episode, self.evaluation, self.cap = episode, evaluation, cap
        for name, objs in self.domain.episode_start(self.base, self.rng).items():
            self.batch[name][self.slot] = objs
        self.step = 0
        self.reward = self.ret = self.discounted = 0.0
        self.done = RUNNING

    def record(self, reward: float, terminal: bool) -> None:
        """Account for one step of this trial's row, which gave ``reward``."""
        self.discounted += self.domain.spec.gamma**self.step * reward
        self.ret += reward
        self.reward = reward
        self.step += 1
        if terminal:
            self.done = TERMINAL
        elif self.cap and self.step >= self.cap:
            self.done = TRUNCATED
