"""An agent node: one agent's learners (one per trial), fed by ``state``.

It subscribes to ``config``, ``control`` and ``state``, never to ``action/**``: nothing
it receives carries another agent's action, except in a run of a learner that must
observe the joint action (MAQL), whose state messages carry it.
"""

from __future__ import annotations

import logging
import time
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
    STATE_COLUMNS,
    ProtocolError,
    column_bytes,
    columns,
    decode,
    encode,
    field,
)

SLOW = 1.0
"""Seconds a tick that grew the Q-tables may take before the node warns that it did:
the env server sends a tick's state again after 1 s without every answer, and this
says why the answer was late (DQL's tables, gigabytes by the end, take seconds)."""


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
        self.last_reply = b""  # the answer to last_tick, sent again if its state comes again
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
        self.last_tick, self.last_reply = tick_base, b""

    def _on_state(self, key: str, payload: bytes) -> None:
        if self.config is None:
            self.rejections.add(key, "state before the configuration")
            return
        try:
            msg = decode(payload, "state", self.keys.run_id)
            tick = field(msg, "tick", int)
            if tick == self.last_tick and self.last_reply:
                # the env server sent it again: our answer is what it lacks, or another's is
                self.log.warning("the state of tick %d came again; answering it again", tick)
                self.bus.publish(self.action_key, self.last_reply)
                return
            if tick <= self.last_tick:
                raise ProtocolError("stale tick")
            e = columns(msg, STATE_COLUMNS)
            objects = self.codec.arrays(msg.get("objects"), len(e["trial"]))
            joint = self._joint(msg, len(e["trial"])) if self.observes_joint else None
        except ProtocolError as exc:
            self.rejections.add(key, exc.reason)
            return
        rows, start = self.agent.table.capacity, time.monotonic()
        fault, actions, sizes = self.agent.observe(
            e["trial"], e["episode"], e["step"], e["evaluation"], e["reward"], e["done"],
            objects["miner"], objects["gold"], joint,
        )  # fmt: skip
        if self.agent.table.capacity != rows:
            took = time.monotonic() - start
            self.log.log(
                logging.WARNING if took >= SLOW else logging.INFO,
                "its Q-tables grew to %d rows in tick %d, which took %.1f s",
                self.agent.table.capacity, tick, took,
            )  # fmt: skip
        if fault:
            self.rejections.add(key, fault)
            return
        self.last_tick = tick
        reply = column_bytes(ACTION_COLUMNS, actions=actions, entries=sizes)
        self.last_reply = encode("action", self.keys.run_id, agent=self.ident, tick=tick, **reply)
        self.bus.publish(self.action_key, self.last_reply)

    def _joint(self, msg: dict, n: int) -> np.ndarray:
        """The (n, miners) joint actions u_{k-1} that led to the state's ``n`` entries.

        Raises:
            ProtocolError: the message has none, or not one valid action per miner and entry.
        """
        spec = self.config.spec
        joint = np.frombuffer(field(msg, "joint", bytes), np.uint8)
        if len(joint) != n * spec.miners or (n and joint.max() >= spec.n_actions):
            raise ProtocolError("bad joint actions")
        return joint.reshape(n, spec.miners)
