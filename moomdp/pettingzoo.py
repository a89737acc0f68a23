"""Every registered domain as a PettingZoo environment.

    from moomdp.pettingzoo import parallel_env

    env = parallel_env("goldmine", observation="kappa")   # domain parameters as keywords
    observations, infos = env.reset(seed=0)
    while env.agents:
        actions = {agent: env.action_space(agent).sample() for agent in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)

``parallel_env`` gives a ``pettingzoo.ParallelEnv``; ``env`` the AEC form, through
PettingZoo's own converter. Both need the optional extra: ``pip install
'moomdp[pettingzoo]'``.

The transitions are the domain's own (the env server runs the same code), and so are
the draws: ``reset(seed=s, options={"trial": t})`` starts trial t of a run with seed
s, drawing its base state and first episode from the generator the env server uses,
and each ``reset()`` without a seed after it starts the trial's next episode, as the
runtime does. Every agent receives the shared reward.

Observations are ``MultiDiscrete`` arrays of object codes (:mod:`moomdp.core.codec`):
``observation="objects"`` (the default) gives every agent every object, class after
class in the domain's order, which is what a state message carries;
``observation="kappa"`` gives each agent its κ(s, z), its own object first, then the
others with the abstracted classes sorted, which is what DOO-Q learns over; in a
partially observable domain (Predator-Prey) that is what the agent sees: 0 for its own
object, then what it sees of each other one, the abstracted classes by rank.
``state()`` is the objects array. Episodes are truncated after ``max_cycles`` steps.
"""

from __future__ import annotations

import functools
import random
from typing import Any

import numpy as np

from moomdp import domains
from moomdp.core.config import RunConfig
from moomdp.core.domain import RANK_SHIFT, SIGHT_SEEN
from moomdp.core.formalism import abstract_state
from moomdp.core.seeding import generator

try:
    from gymnasium import spaces
    from pettingzoo import ParallelEnv
    from pettingzoo.utils.conversions import parallel_to_aec
except ImportError as exc:  # the optional extra is missing
    raise ImportError(
        f"moomdp.pettingzoo needs PettingZoo and Gymnasium: pip install 'moomdp[pettingzoo]' ({exc})"
    ) from None

OBSERVATIONS = ("objects", "kappa")


class MoomdpParallelEnv(ParallelEnv):
    """One registered domain as a PettingZoo ``ParallelEnv``; see the module docstring."""

    metadata = {"render_modes": ["ansi"], "is_parallelizable": True}

    def __init__(
        self,
        domain: str = "goldmine",
        observation: str = "objects",
        max_cycles: int = 500,
        gamma: float = RunConfig.gamma,
        render_mode: str | None = None,
        **params: Any,
    ) -> None:
        if observation not in OBSERVATIONS:
            raise ValueError(f"observation must be one of {', '.join(OBSERVATIONS)}, not {observation!r}")
        if render_mode not in (None, "ansi"):
            raise ValueError(f"render_mode must be None or 'ansi', not {render_mode!r}")
        self.domain = domains.make(domain, params, gamma)
        self.metadata = {**self.metadata, "name": f"moomdp_{domain}_v0"}
        self.observation, self.max_cycles, self.render_mode = observation, max_cycles, render_mode
        self.codec = self.domain.codec()
        self.possible_agents = [a.id for a in self.domain.agents]
        self.agents: list[str] = []
        self._by_id = {a.id: a for a in self.domain.agents}
        self._classes = [c.name for c in self.domain.classes]
        self._sizes = {name: len(self.codec.values[name]) for name in self._classes}
        self.state_space = spaces.MultiDiscrete(
            [self._sizes[name] for name in self._classes for _ in range(self.codec.counts[name])]
        )
        self._rng: random.Random | None = None
        self._base: dict | None = None
        self._state: dict | None = None
        self._steps = 0

    @functools.cache  # noqa: B019 (one space object per agent, as PettingZoo asks)
    def observation_space(self, agent: str) -> spaces.MultiDiscrete:
        if self.observation == "objects":
            return self.state_space
        me = self._by_id[agent]
        partial = self.domain.partial
        seen = self._sight(agent) & SIGHT_SEEN
        counts = [1 if partial else self._sizes[me.cls]]
        for c, name in enumerate(self._classes):
            n = self.codec.counts[name] - (name == me.cls)
            counts += [int(seen[c].max()) + 1 if partial else self._sizes[name]] * n
        return spaces.MultiDiscrete(counts)

    @functools.cache  # noqa: B019
    def _sight(self, agent: str) -> np.ndarray:
        """The domain's sight table for ``agent`` (empty unless it is partial)."""
        return self.domain.sight_table(self._by_id[agent], self.codec)

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Discrete:
        return spaces.Discrete(len(self._by_id[agent].actions))

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        if seed is not None or self._rng is None:
            trial = int((options or {}).get("trial", 0))
            self._rng = generator(seed, trial, "env") if seed is not None else random.Random()
            self._base = self.domain.base_state(self._rng)
        self._state = self.domain.episode_start(self._base, self._rng)
        self._steps = 0
        self.agents = list(self.possible_agents)
        return self._observations(), {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if not self.agents:
            raise RuntimeError("the episode is over: call reset() first")
        joint = [None if actions.get(a) is None else int(actions[a]) for a in self.possible_agents]
        reward = float(self.domain.step(self._state, joint, self._rng))
        self._steps += 1
        ended = bool(self.domain.terminal(self._state))
        capped = not ended and self._steps >= self.max_cycles
        agents = self.agents
        observations = self._observations()
        rewards = {a: reward for a in agents}
        terminations = {a: ended for a in agents}
        truncations = {a: capped for a in agents}
        infos = {a: {} for a in agents}
        if ended or capped:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def _observations(self) -> dict[str, np.ndarray]:
        codes = self.codec.code(self._state)
        if self.observation == "objects":
            flat = self._flat(codes)
            return {a: flat.copy() for a in self.agents}
        out = {}
        abstracted, ties_by_id = self.domain.abstracted, self.domain.ties_by_id
        for a in self.agents:
            me = self._by_id[a]
            sight = None
            if self.domain.partial:
                table, own = self._sight(a), codes[me.cls][me.index]
                column = {name: c for c, name in enumerate(self._classes)}

                def sight(name: str, code: int, table=table, own=own, column=column) -> tuple[int, int]:
                    packed = int(table[column[name], own, code])
                    return packed & SIGHT_SEEN, packed >> RANK_SHIFT

            key = abstract_state(codes, me.cls, me.index, self._classes, abstracted, sight, ties_by_id)
            out[a] = np.array(key, np.int64)
        return out

    def _flat(self, codes: dict[str, list[int]]) -> np.ndarray:
        return np.array([c for name in self._classes for c in codes[name]], np.int64)

    def state(self) -> np.ndarray:
        return self._flat(self.codec.code(self._state))

    def render(self) -> str | None:
        if self.render_mode != "ansi" or self._state is None:
            return None
        return "\n".join(self.domain.render(self._state))

    def close(self) -> None:
        pass


def parallel_env(domain: str = "goldmine", **kwargs: Any) -> MoomdpParallelEnv:
    """Domain ``domain`` as a ``ParallelEnv`` (keywords: see :class:`MoomdpParallelEnv`,
    plus the domain's parameters)."""
    return MoomdpParallelEnv(domain, **kwargs)


def env(domain: str = "goldmine", **kwargs: Any) -> Any:
    """Domain ``domain`` as a PettingZoo AEC environment, through ``parallel_to_aec``."""
    return parallel_to_aec(parallel_env(domain, **kwargs))
