"""Hysteretic Q-learning (Matignon, Laurent and Le Fort-Piat, IROS 2007) as a learner of
your own: an example of :mod:`moomdp.learners.learner`, outside the package.

Each agent learns Q(κ, a) over its own actions only, like independent Q-learning, but
with two learning rates: ``ALPHA`` when an update raises a value and the smaller
``BETA`` when it lowers one. A teammate's exploration makes a good action look bad
now and then; learning slowly from such drops keeps the agents optimistic about each
other, the same idea as DOO-Q's optimistic max update, which is the limit ``BETA = 0``
with ``ALPHA = 1``.

Run it beside DOO-Q, on the same trials, from the repository's root::

    moomdp run --algorithm dooq --learner examples.hysteretic:HystereticQ
"""

from __future__ import annotations

from typing import Any

from moomdp import Learner, Observation, Setting
from moomdp.learners.learner import RUNNING, TERMINAL

ALPHA = 0.1
"""Learning rate of an update that raises a value."""
BETA = 0.01
"""Learning rate of an update that lowers a value."""


class HystereticQ(Learner):
    """Hysteretic Q-learning over κ and the agent's own actions, epsilon-greedy."""

    def __init__(self, setting: Setting) -> None:
        super().__init__(setting)
        self.q: dict[tuple[int, ...], list[float]] = {}
        self.last: tuple[tuple[int, ...], int] | None = None  # (κ, action) to learn from

    def observe(self, obs: Observation) -> int:
        if obs.step == 0:
            self.last = None  # an episode starts: nothing to learn from yet
        if self.last is not None:
            key, action = self.last
            follow = 0.0 if obs.done == TERMINAL else max(self.q.get(obs.kappa, [0.0]))
            values = self.q[key]
            delta = obs.reward + self.setting.gamma * follow - values[action]
            values[action] += (ALPHA if delta >= 0 else BETA) * delta
        self.last = None
        if obs.done != RUNNING:
            return 0  # ignored: the episode is over
        action = self._act(obs)
        if not obs.evaluation:  # evaluations measure the policy, and learn nothing
            self.q.setdefault(obs.kappa, [0.0] * self.setting.n_actions)
            self.last = (obs.kappa, action)
        return action

    def _act(self, obs: Observation) -> int:
        """Epsilon-greedy in learning episodes, greedy in evaluations; ties at random."""
        rng, n = self.setting.rng, self.setting.n_actions
        if not obs.evaluation and rng.random() < self.setting.epsilon:
            return int(rng.integers(n))
        values = self.q.get(obs.kappa, [0.0] * n)
        best = max(values)
        ties = [a for a, v in enumerate(values) if v == best]
        return ties[int(rng.integers(len(ties)))] if len(ties) > 1 else ties[0]

    def state(self) -> Any:
        return {"q": self.q, "last": self.last}

    def load(self, state: Any) -> None:
        self.q, self.last = state["q"], state["last"]

    def size(self) -> int:
        return len(self.q) * self.setting.n_actions
