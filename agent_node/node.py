"""An agent node: one miner's learners (one per trial), fed only by ``state``.

It subscribes to ``config``, ``control`` and ``state``, never to ``action/**``:
nothing it receives carries another agent's action.
"""

from __future__ import annotations

from collections.abc import Sequence

from moomdp.agent import LearningAgent
from moomdp.bus import Bus
from moomdp.component import Participant, RunError
from moomdp.config import RunConfig
from moomdp.protocol import ProtocolError, decode, encode, field


class AgentNode(Participant):
    """Agent ``agent_id`` (``miner-<i>``) of run ``run_id``."""

    role = "agent"

    def __init__(self, bus: Bus, run_id: str, agent_id: str, timeout: float = 30.0) -> None:
        self.ident = agent_id
        super().__init__(bus, run_id, timeout)
        self.agents: dict[int, LearningAgent] = {}
        self.released: set[int] = set()
        self.last_tick = 0
        self.action_key = self.keys.action(agent_id)
        bus.subscribe(self.keys.state, self._on_state)

    def configure(self, config: RunConfig) -> None:
        if self.ident not in config.agent_ids:
            raise RunError(
                f"agent id {self.ident} is not in run {config.run_id} "
                f"(its agents are {', '.join(config.agent_ids)})"
            )
        self.codec = LearningAgent.codec(config)

    def release(self, trials: Sequence[int]) -> None:
        for trial in trials:
            self.agents.pop(trial, None)
            self.released.add(trial)

    def _on_state(self, key: str, payload: bytes) -> None:
        config = self.config
        if config is None:
            self.rejections.add(key, "state before the configuration")
            return
        try:
            msg = decode(payload, "state", self.keys.run_id)
            tick = field(msg, "tick", int)
            if tick <= self.last_tick:
                raise ProtocolError("stale tick")
            entries = [self._parse(e, config) for e in field(msg, "trials", tuple)]
            if len({e[0] for e in entries}) != len(entries):
                raise ProtocolError("duplicate trial")
        except ProtocolError as exc:
            self.rejections.add(key, exc.reason)
            return
        self.last_tick = tick
        replies = []
        for trial, episode, step, evaluation, reward, done, state in entries:
            agent = self.agents[trial]
            action = agent.observe(episode, step, evaluation, reward, done, state)
            replies.append((trial, episode, step, action, agent.learner.entries))
        self.bus.publish(
            self.action_key,
            encode("action", self.keys.run_id, agent=self.ident, tick=tick, trials=replies),
        )

    def _parse(self, entry: object, config: RunConfig) -> tuple:
        """Validate one state entry; return it with the objects as id-less rows."""
        if not isinstance(entry, tuple) or len(entry) != 7:
            raise ProtocolError("bad state entry")
        trial, episode, step, evaluation, reward, done, objects = entry
        if not (
            type(trial) is int
            and type(episode) is int
            and type(step) is int
            and isinstance(evaluation, bool)
            and isinstance(reward, float)
            and done in (0, 1, 2)
        ):
            raise ProtocolError("bad state entry")
        if not 0 <= trial < config.trials or trial in self.released:
            raise ProtocolError("unknown or finished trial")
        agent = self.agents.get(trial)
        if agent is None:
            agent = self.agents[trial] = LearningAgent(config, self.ident, trial, self.codec)
        if not agent.expects(episode, step):
            raise ProtocolError("step out of sequence")
        return trial, episode, step, evaluation, reward, done, self.codec.decode(objects)
