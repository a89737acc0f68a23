"""One trial's environment: its base state, its generator and the episode in progress,
its state kept as the object codes it goes on the wire as."""

from __future__ import annotations

from collections.abc import Sequence

from moomdp.codec import StateCodec
from moomdp.goldmine import Goldmine
from moomdp.goldmine_codes import CodedGoldmine
from moomdp.protocol import RUNNING, TERMINAL, TRUNCATED
from moomdp.seeding import generator


class TrialEnvironment:
    """Runs the episodes of trial ``trial`` in the order the orchestrator asks for them.

    The generator ``(seed, trial, "env")`` draws the base state first, then one
    permutation per episode, so the states depend only on the episode sequence.
    """

    def __init__(
        self, domain: Goldmine, codec: StateCodec, dynamics: CodedGoldmine, seed: int, trial: int
    ) -> None:
        self.domain = domain
        self.dynamics = dynamics
        self.gamma = domain.spec.gamma
        self.trial = trial
        self.rng = generator(seed, trial, "env")
        self.base = codec.code(domain.base_state(self.rng))
        self.episode = -1
        self.evaluation = False
        self.cap = 0
        self.state = {name: list(codes) for name, codes in self.base.items()}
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
        self.state = self.domain.episode_start(self.base, self.rng)
        self.step = 0
        self.reward = self.ret = self.discounted = 0.0
        self.done = RUNNING

    def act(self, joint_action: Sequence[int | None]) -> None:
        """Apply one joint action (in agent order; None: the miner does not act)."""
        state = self.state
        reward = self.dynamics.step(state["miner"], state["gold"], joint_action)
        self.discounted += self.gamma**self.step * reward
        self.ret += reward
        self.reward = reward
        self.step += 1
        if self.dynamics.terminal(state["gold"]):
            self.done = TERMINAL
        elif self.cap and self.step >= self.cap:
            self.done = TRUNCATED
