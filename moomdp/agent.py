"""One agent in one trial: κ, its learner and the transition it is waiting to learn from."""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence

from moomdp.algorithms import make_learner
from moomdp.codec import StateCodec
from moomdp.config import RunConfig
from moomdp.goldmine import Goldmine
from moomdp.protocol import NO_ACTION, RUNNING, TERMINAL
from moomdp.seeding import generator

KEY_CLASSES = ("miner", "gold")


class LearningAgent:
    """Agent node ``agent_id``'s learner in one trial, following Algorithm 1 step by step.

    Each :meth:`observe` gets s_k with r_{k-1}: it learns from
    (s̃_{k-1}, a_{k-1}, r_{k-1}, s̃_k) in learning episodes, then picks a_k. A MAQL
    learner learns from the joint action u_{k-1} instead of its own a_{k-1}.
    """

    def __init__(self, config: RunConfig, agent_id: str, trial: int, codec: StateCodec) -> None:
        self.role = config.roles[config.agent_ids.index(agent_id)]
        self.index = self.role.view
        self.sort_miners = "miner" in self.role.abstracted
        self.sort_gold = "gold" in self.role.abstracted
        self.pack = codec.pack
        rng = generator(config.seed, trial, agent_id)
        spec = config.spec
        self.learner = make_learner(config.algorithm, self.role, spec, rng, config.gamma, config.epsilon)
        self.episode = -1
        self.step = -1
        self.prev: tuple[Hashable, int] | None = None

    def snapshot(self) -> dict:
        """Between episodes: the learner and the last episode seen."""
        return {"learner": self.learner.snapshot(), "episode": self.episode}

    def restore(self, snap: dict) -> None:
        self.learner.restore(snap["learner"])
        self.episode, self.step, self.prev = snap["episode"], -1, None

    def expects(self, episode: int, step: int) -> bool:
        """Whether (episode, step) is the next observation: the step after the last
        one, or the first step of a later episode."""
        if step == 0:
            return episode > self.episode
        return episode == self.episode and step == self.step + 1

    @staticmethod
    def codec(config: RunConfig) -> StateCodec:
        """The codec of the objects an agent of ``config`` receives."""
        return StateCodec.of(Goldmine(config.spec))

    def key(self, state: Mapping[str, Sequence[int]]) -> int:
        """κ(s, z) of a state in object codes, packed into one int: ``abstract_state``
        over ``KEY_CLASSES``, unrolled for Goldmine's two classes (it runs for every
        agent on every step; ``tests/test_kappa.py`` checks the two agree)."""
        miners, i = state["miner"], self.index
        others = miners[:i] + miners[i + 1 :]
        gold = state["gold"]
        key = [miners[i]]
        key += sorted(others) if self.sort_miners else others
        key += sorted(gold) if self.sort_gold else gold
        return self.pack(key)

    def observe(
        self,
        episode: int,
        step: int,
        evaluation: bool,
        reward: float,
        done: int,
        state: Mapping[str, Sequence[int]],
        joint: tuple[int, ...] | None = None,
    ) -> int:
        """Learn from the last transition and return this step's action (or
        ``NO_ACTION`` once the episode is over). ``joint`` is u_{k-1}, for MAQL."""
        key = self.key(state)
        if step == 0:
            self.prev = None
        self.episode, self.step = episode, step
        if self.prev is not None and not evaluation:
            prev_key, prev_action = self.prev
            if joint is not None:
                prev_action = self.learner.joint_index(joint)
            self.learner.update(prev_key, prev_action, reward, None if done == TERMINAL else key)
        if done != RUNNING:
            self.prev = None
            return NO_ACTION
        action = self.learner.act(key, explore=not evaluation)
        self.prev = (key, action)
        return action
