"""An agent node: one agent's learners (one per trial), fed by ``state``.

It subscribes to ``config``, ``control`` and ``state``, never to ``action/**``: nothing
it receives carries another agent's action. A MAQL node, which must observe the joint
action, also subscribes to ``joint``; no other node does.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from moomdp.agent import LearningAgent
from moomdp.bus import Bus
from moomdp.component import Participant, RunError
from moomdp.config import RunConfig
from moomdp.protocol import ACTION, COUNT, FLAG, FLOAT, INT, ProtocolError, column, decode, encode, field


class AgentNode(Participant):
    """Agent ``agent_id`` (``miner-<i>``, or ``saql``) of run ``run_id``."""

    role = "agent"

    def __init__(
        self, bus: Bus, run_id: str, agent_id: str, timeout: float = 30.0, state_dir: Path | None = None
    ) -> None:
        self.ident = agent_id
        super().__init__(bus, run_id, timeout, state_dir)
        self.last_tick = 0
        self.joints: dict[int, tuple[int, int, tuple[int, ...]]] = {}  # trial -> (episode, step, u)
        self.deferred: tuple[str, bytes] | None = None  # a state that came before its joint
        self.action_key = self.keys.action(agent_id)
        bus.subscribe(self.keys.state, self._on_state)

    def configure(self, config: RunConfig) -> None:
        if self.ident not in config.agent_ids:
            raise RunError(
                f"agent id {self.ident} is not in run {config.run_id} "
                f"(its agents are {', '.join(config.agent_ids)})"
            )
        self.codec = LearningAgent.codec(config)
        self.agent_role = config.roles[config.agent_ids.index(self.ident)]
        self.observes_joint = self.agent_role.observes_joint
        if self.observes_joint:
            self.bus.subscribe(self.keys.joint, self._on_joint)

    def new_trial(self, trial: int) -> LearningAgent:
        return LearningAgent(self.config, self.ident, trial)

    def rewind(self, tick_base: int) -> None:
        self.last_tick, self.joints, self.deferred = tick_base, {}, None

    def _on_state(self, key: str, payload: bytes) -> None:
        if self.config is None:
            self.rejections.add(key, "state before the configuration")
            return
        try:
            msg = decode(payload, "state", self.keys.run_id)
            tick = field(msg, "tick", int)
            if tick <= self.last_tick:
                raise ProtocolError("stale tick")
            trials, episodes, steps, evaluations, rewards, dones, codes = self._parse(msg)
        except ProtocolError as exc:
            self.rejections.add(key, exc.reason)
            return
        joints = self.joints
        if self.observes_joint and any(
            joints.get(t, ())[:2] != (e, k - 1) for t, e, k in zip(trials, episodes, steps) if k
        ):
            self.deferred = (key, payload)  # u_{k-1} is still on its way
            return
        self.last_tick = tick
        keys = LearningAgent.keys(self.codec, self.agent_role, codes)
        actions, entries = [], []
        for trial, episode, step, evaluation, reward, done, state_key in zip(
            trials, episodes, steps, evaluations, rewards, dones, keys
        ):
            agent = self.trials[trial]
            joint = joints[trial][2] if self.observes_joint and step else None
            actions.append(agent.observe(episode, step, evaluation, reward, done, state_key, joint))
            entries.append(agent.learner.entries)
        reply = encode(
            "action",
            self.keys.run_id,
            agent=self.ident,
            tick=tick,
            trial=msg["trial"],
            episode=msg["episode"],
            step=msg["step"],
            action=np.array(actions, dtype=ACTION).tobytes(),
            entries=np.array(entries, dtype=COUNT).tobytes(),
        )
        self.bus.publish(self.action_key, reply)

    def _on_joint(self, key: str, payload: bytes) -> None:
        spec = self.config.spec
        try:
            msg = decode(payload, "joint", self.keys.run_id)
            trials = column(msg, "trial", INT)
            n = len(trials)
            episodes, steps = column(msg, "episode", INT, n), column(msg, "step", INT, n)
            joint = column(msg, "joint", ACTION, n * spec.miners).reshape(n, spec.miners)
            if ((joint < 0) | (joint >= spec.n_actions)).any():
                raise ProtocolError("joint action out of range")
        except ProtocolError as exc:
            self.rejections.add(key, exc.reason)
            return
        for trial, episode, step, u in zip(*(c.tolist() for c in (trials, episodes, steps, joint))):
            self.joints[trial] = (episode, step, tuple(u))
        if self.deferred is not None:
            state_key, state_payload = self.deferred
            self.deferred = None
            self._on_state(state_key, state_payload)

    def _parse(self, msg: dict) -> tuple:
        """Validate a state message's columns; return them as lists, with the codes."""
        trials = column(msg, "trial", INT).tolist()
        n = len(trials)
        episodes, steps, evaluations, dones = (
            column(msg, name, dtype, n).tolist()
            for name, dtype in (("episode", INT), ("step", INT), ("evaluation", FLAG), ("done", FLAG))
        )
        rewards = column(msg, "reward", FLOAT, n).tolist()
        # lists, not arrays: a few trials are the common case, where numpy's calls cost most
        if max(evaluations, default=0) > 1 or max(dones, default=0) > 2 or not math.isfinite(sum(rewards)):
            raise ProtocolError("bad state entry")
        codes = self.codec.parse(msg.get("objects"), n)
        if len(set(trials)) != n:
            raise ProtocolError("duplicate trial")
        numbers = self.config.trial_numbers
        for trial, episode, step in zip(trials, episodes, steps):
            if trial not in numbers or trial in self.released:
                raise ProtocolError("unknown or finished trial")
            agent = self.trials.get(trial)
            if agent is None:
                agent = self.trials[trial] = self.new_trial(trial)
            if not agent.expects(episode, step):
                raise ProtocolError("step out of sequence")
        return trials, episodes, steps, [e == 1 for e in evaluations], rewards, dones, codes
