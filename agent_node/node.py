"""An agent node: one agent's learners (one per trial), fed by ``state``.

It subscribes to ``config``, ``control`` and ``state``, never to ``action/**``: nothing
it receives carries another agent's action. A MAQL node, which must observe the joint
action, also subscribes to ``joint``; no other node does.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from moomdp.agent import LearningAgent
from moomdp.bus import Bus
from moomdp.component import Participant, RunError
from moomdp.config import RunConfig
from moomdp.protocol import (
    ACTION_COLUMNS,
    JOINT_COLUMNS,
    STATE_COLUMNS,
    ProtocolError,
    column_bytes,
    columns,
    decode,
    encode,
    field,
)


class AgentTrial:
    """What the node keeps per trial: its slot of the agent."""

    def __init__(self, agent: LearningAgent, slot: int) -> None:
        self.agent, self.slot = agent, slot

    def snapshot(self) -> dict[str, Any]:
        return self.agent.snapshot(self.slot)

    def restore(self, snap: dict[str, Any]) -> None:
        self.agent.restore(self.slot, snap)


class AgentNode(Participant):
    """Agent ``agent_id`` (``miner-<i>``, or ``saql``) of run ``run_id``."""

    role = "agent"

    def __init__(
        self, bus: Bus, run_id: str, agent_id: str, timeout: float = 30.0, state_dir: Path | None = None
    ) -> None:
        self.ident = agent_id
        super().__init__(bus, run_id, timeout, state_dir)
        self.last_tick = 0
        self.deferred: tuple[str, bytes] | None = None  # a state that came before its joint
        self.action_key = self.keys.action(agent_id)
        bus.subscribe(self.keys.state, self._on_state, stream=True)

    def configure(self, config: RunConfig) -> None:
        if self.ident not in config.agent_ids:
            raise RunError(
                f"agent id {self.ident} is not in run {config.run_id} "
                f"(its agents are {', '.join(config.agent_ids)})"
            )
        self.codec = LearningAgent.codec(config)
        self.agent = LearningAgent(config, self.ident)
        self.first = config.first_trial
        self.trials = {t: AgentTrial(self.agent, t - self.first) for t in config.trial_numbers}
        self.observes_joint = config.roles[config.agent_ids.index(self.ident)].observes_joint
        if self.observes_joint:
            # per slot, the last joint action received and the (episode, step) it was taken at
            self.joint_at = np.full((config.trials, 2), -1, np.int64)
            self.joint = np.zeros((config.trials, config.spec.miners), np.uint8)
            self.bus.subscribe(self.keys.joint, self._on_joint, stream=True)

    def new_trial(self, trial: int) -> AgentTrial:
        slot = trial - self.first
        self.agent.start(slot)
        return AgentTrial(self.agent, slot)

    def release(self, trials: Sequence[int]) -> None:
        for trial in trials:
            if trial in self.trials:
                self.agent.release(self.trials[trial].slot)
        super().release(trials)

    def restore(self, state: dict, tick_base: int) -> None:
        super().restore(state, tick_base)
        for trial in self.released:
            self.agent.release(trial - self.first)

    def rewind(self, tick_base: int) -> None:
        self.last_tick, self.deferred = tick_base, None
        if self.observes_joint:
            self.joint_at[:] = -1

    def _on_state(self, key: str, payload: bytes) -> None:
        if self.config is None:
            self.rejections.add(key, "state before the configuration")
            return
        try:
            msg = decode(payload, "state", self.keys.run_id)
            tick = field(msg, "tick", int)
            if tick <= self.last_tick:
                raise ProtocolError("stale tick")
            e = columns(msg, STATE_COLUMNS)
            objects = self.codec.arrays(msg.get("objects"), len(e["trial"]))
            joint = self._joint(e) if self.observes_joint else None
        except ProtocolError as exc:
            self.rejections.add(key, exc.reason)
            return
        if self.observes_joint and joint is None:
            self.deferred = (key, payload)  # u_{k-1} is still on its way
            return
        fault, actions, sizes = self.agent.observe(
            e["trial"], e["episode"], e["step"], e["evaluation"], e["reward"], e["done"],
            objects["miner"], objects["gold"], joint,
        )  # fmt: skip
        if fault:
            self.rejections.add(key, fault)
            return
        self.last_tick = tick
        reply = column_bytes(ACTION_COLUMNS, actions=actions, entries=sizes)
        self.bus.publish(
            self.action_key, encode("action", self.keys.run_id, agent=self.ident, tick=tick, **reply)
        )

    def _joint(self, e: dict[str, np.ndarray]) -> np.ndarray | None:
        """u_{k-1} of each entry (anything at step 0), or None while one is missing.

        Raises:
            ProtocolError: an entry's trial is not one of the run's.
        """
        slots = e["trial"].astype(np.int64) - self.first
        if len(slots) and (slots.min() < 0 or slots.max() >= len(self.joint)):
            raise ProtocolError("unknown or finished trial")
        at = self.joint_at[slots]
        waiting = (e["step"] > 0) & (
            (at[:, 0] != e["episode"]) | (at[:, 1] != e["step"].astype(np.int64) - 1)
        )
        return None if waiting.any() else self.joint[slots]

    def _on_joint(self, key: str, payload: bytes) -> None:
        spec = self.config.spec
        try:
            msg = decode(payload, "joint", self.keys.run_id)
            entries = columns(msg, JOINT_COLUMNS)
            joint = field(msg, "joint", bytes)
            n = len(entries["trial"])
            slots = entries["trial"].astype(np.int64) - self.first
            if len(joint) != n * spec.miners or (n and max(joint) >= spec.n_actions):
                raise ProtocolError("bad joint message")
            if n and (slots.min() < 0 or slots.max() >= len(self.joint)):
                raise ProtocolError("bad joint message")
        except ProtocolError:
            self.rejections.add(key, "bad joint message")
            return
        self.joint[slots] = np.frombuffer(joint, np.uint8).reshape(n, spec.miners)
        self.joint_at[slots, 0], self.joint_at[slots, 1] = entries["episode"], entries["step"]
        if self.deferred is not None:
            state_key, state_payload = self.deferred
            self.deferred = None
            self._on_state(state_key, state_payload)
