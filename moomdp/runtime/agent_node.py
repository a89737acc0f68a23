"""An agent node: one agent's learners (one per trial and algorithm), fed by ``state``.

It subscribes to ``config``, ``control`` and ``state``, never to ``action/**``: nothing
it receives carries another agent's action, except the joint actions of the trials of a
learner that must observe them (MAQL), which the state messages carry.
"""

from __future__ import annotations

import functools
import logging
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from moomdp.core.algorithms import hosted
from moomdp.core.codec import StateCodec
from moomdp.core.config import RunConfig
from moomdp.core.protocol import (
    ACTION_COLUMNS,
    MAX_PAYLOAD,
    STATE_COLUMNS,
    ProtocolError,
    columns,
    decode,
    encode,
    field,
)
from moomdp.core.step_messages import UNREAD, AnswerSchema, StateSchema
from moomdp.learners import learner
from moomdp.learners.agent import STALE, Entries, HostedAgent, LearningAgent, TrialAgent, objects
from moomdp.runtime.bus import Bus
from moomdp.runtime.component import Participant, RunError

SLOW = 1.0
"""Seconds a tick that grew the Q-tables may take before the node warns that it did:
the env server sends a tick's state again after 1 s without every answer, and this
says why the answer was late (DQL's tables, gigabytes by the end, take seconds)."""


def _learner_failure_ends_run(method: Callable) -> Callable:
    """A method of the node's that runs learners' code: a learner of one's own that
    fails (a LearnerError) ends the run, with its traceback in the log."""

    @functools.wraps(method)
    def call(self: AgentNode, *args: Any) -> Any:
        try:
            return method(self, *args)
        except learner.LearnerError as exc:
            self.log.error("%s", exc, exc_info=exc.__cause__)
            raise RunError(str(exc)) from None

    return call


class StateReader:
    """State messages read once per payload by the nodes of a process.

    In loopback every agent node receives the very same payload object, and all of them
    would decode it and turn its byte strings into the same arrays; the last payload
    read is kept with its message and its entries, which are read-only, so the nodes
    after the first one share them. A payload is immutable bytes, so the same object
    means the same message. Over Zenoh each process reads each payload once anyway.
    """

    last: tuple[bytes, str, dict[str, Any]] | None = None
    last_entries: tuple[bytes, Mapping[str, int], Entries] | None = None

    @classmethod
    def message(cls, payload: bytes, run_id: str) -> dict[str, Any]:
        """:func:`moomdp.core.protocol.decode` of a state message of run ``run_id``."""
        last = cls.last
        if last is not None and last[0] is payload and last[1] == run_id:
            return last[2]
        msg = decode(payload, "state", run_id)
        cls.last = (payload, run_id, msg)
        return msg

    @classmethod
    def entries(cls, payload: bytes, msg: dict[str, Any], codec: StateCodec) -> Entries:
        """The entries of ``msg``, the decoded ``payload``, in ``codec``'s objects.

        Raises:
            ProtocolError: a column or a class's objects are missing or of the wrong size.
        """
        last = cls.last_entries
        if last is not None and last[0] is payload and last[1] == codec.counts:
            return last[2]
        e = columns(msg, STATE_COLUMNS)  # in Entries' order
        codes = objects(codec, codec.arrays(msg.get("objects"), len(e["trial"])))
        codes.flags.writeable = False
        entries = Entries(*e.values(), codes)
        cls.last_entries = (payload, codec.counts, entries)
        return entries


class AgentTrial:
    """What the node keeps per trial: its slot of the agent of its algorithm."""

    def __init__(self, agent: TrialAgent, slot: int) -> None:
        self.agent, self.slot = agent, slot

    def snapshot(self) -> dict[str, Any]:
        return self.agent.snapshot(self.slot)

    def restore(self, snap: dict[str, Any]) -> None:
        self.agent.restore(self.slot, snap)


class AgentNode(Participant):
    """Agent ``agent_id`` (one of the domain's agents, or ``saql``) of run ``run_id``.

    ``learners``: the learners of your own (``MODULE:CLASS``) it may run; it imports
    them now, and never one that only the run configuration names.

    Raises:
        LearnerError: one of ``learners`` cannot be loaded.
    """

    role = "agent"

    def __init__(
        self,
        bus: Bus,
        run_id: str,
        agent_id: str,
        timeout: float = 30.0,
        state_dir: Path | None = None,
        learners: Sequence[str] = (),
    ) -> None:
        self.ident = agent_id
        self.learner_classes = {spec: learner.load(spec) for spec in learners}
        super().__init__(bus, run_id, timeout, state_dir)
        self.last_tick = 0
        self.last_reply = b""  # the answer to last_tick, sent again if its state comes again
        self.action_key = self.keys.action(agent_id)
        bus.subscribe(self.keys.state, self._on_state, stream=True)

    @_learner_failure_ends_run
    def configure(self, config: RunConfig) -> None:
        if self.ident not in config.agent_ids:
            raise RunError(
                f"agent id {self.ident} is not in run {config.run_id} "
                f"(its agents are {', '.join(config.agent_ids)})"
            )
        self.codec = config.domain_model.codec()
        self.n_agents = len(config.domain_model.agents)
        self.radix = len(config.domain_model.agents[0].actions)  # of a joint action (MAQL: agents alike)
        self.agents = [self._agent(config, a) for a in config.algorithms]
        self.first, self.period = config.first_trial, config.trials  # trials of each algorithm
        self.trials = {t: self._place(t) for t in config.trial_numbers}
        # per-tick buffers, kept while the number of entries stays the same
        self.every = np.arange(0)
        self.answers: tuple[np.ndarray, np.ndarray] | None = None
        self.direct = self._direct(config)
        self.schema = StateSchema(config.run_id, self.codec)
        self.answer = AnswerSchema(config.run_id, self.ident)
        # where the compiled call puts a message's tick and its answer's length, and the answer
        self.read, self.reply = np.zeros(2, np.int64), np.zeros(0, np.uint8)
        self.tick_message: Callable[[bytes, int], int] | None = None  # the direct agent's, once answering

    def _direct(self, config: RunConfig) -> LearningAgent | None:
        """The agent whose ticks are one compiled call that reads the state message too
        (:meth:`LearningAgent.message_tick`): the node's only agent, if it is a
        built-in learner that takes no joint actions; else None."""
        (agent,) = self.agents if len(self.agents) == 1 else (None,)
        return agent if isinstance(agent, LearningAgent) and not agent.observes_joint else None

    def _agent(self, config: RunConfig, algorithm: str) -> TrialAgent:
        """This agent's learners of ``algorithm``."""
        if not hosted(algorithm):
            return LearningAgent(config, self.ident, algorithm)
        if algorithm not in self.learner_classes:
            raise RunError(
                f"run {config.run_id} runs the learner {algorithm}, which {self.ident} was not "
                f"started with: start it with --learner {algorithm}"
            )
        return HostedAgent(config, self.ident, algorithm, self.learner_classes[algorithm])

    def new_trial(self, trial: int) -> AgentTrial:
        handle = self._place(trial)
        handle.agent.start(handle.slot)
        return handle

    def release(self, trials: Sequence[int]) -> None:
        for trial in trials:
            if trial in self.trials:
                self.trials[trial].agent.release(self.trials[trial].slot)
        super().release(trials)

    @_learner_failure_ends_run
    def snapshot(self) -> dict:
        return super().snapshot()

    @_learner_failure_ends_run
    def restore(self, state: dict, tick_base: int) -> None:
        super().restore(state, tick_base)
        for trial in self.released:
            handle = self._place(trial)
            handle.agent.release(handle.slot)

    def _place(self, trial: int) -> AgentTrial:
        """The agent (that of the trial's algorithm) and slot of a trial on the wire."""
        a, slot = divmod(trial - self.first, self.period)
        return AgentTrial(self.agents[a], slot)

    def rewind(self, tick_base: int) -> None:
        self.last_tick, self.last_reply = tick_base, b""

    @_learner_failure_ends_run
    def _on_state(self, key: str, payload: bytes) -> None:
        if self.config is None:
            self.rejections.add(key, "state before the configuration")
            return
        if self.direct is not None and self.answers is not None and self._tick_directly(key, payload):
            return
        try:
            msg = StateReader.message(payload, self.keys.run_id)
            tick = field(msg, "tick", int)
            if tick <= self.last_tick:
                self._old(key, tick)
                return
            entries = StateReader.entries(payload, msg, self.codec)
            parts = self._parts(entries.trials)
            joint = [self._joint(msg, len(mine)) if agent.observes_joint else None for agent, mine in parts]
        except ProtocolError as exc:
            self.rejections.add(key, exc.reason)
            return
        actions, sizes = self._answers(len(entries.trials))
        rows = [agent.capacity for agent in self.agents]
        start = time.monotonic()
        fault = self._learn(entries, parts, joint, actions, sizes)
        self._report_growth(tick, rows, start)
        if fault:
            self.rejections.add(key, fault)
            return
        reply = encode(
            "action", self.keys.run_id, agent=self.ident, tick=tick, actions=actions.tobytes(),
            entries=sizes.tobytes(),
        )  # fmt: skip
        self._send(tick, reply)

    def _tick_directly(self, key: str, payload: bytes) -> bool:
        """Read, learn from and answer the state message ``payload`` in one compiled call
        (:mod:`moomdp.core.step_messages`), or return False with nothing changed for a
        message that the Python reader must read: the two give each message the same
        outcome, but each of the Python one's ten-odd calls costs several times its hot
        cost in an agent's own process."""
        if len(payload) > MAX_PAYLOAD:
            return False
        agent = self.direct
        if self.tick_message is None:
            buffers = self.read, *self.answers, self.reply
            self.tick_message = agent.message_tick(self.schema, self.answer, *buffers)
        rows = [agent.capacity]
        start = time.monotonic()
        status = self.tick_message(payload, self.last_tick)
        if status == UNREAD:
            return False
        tick = int(self.read[0])
        if status == STALE:
            self._old(key, tick)
            return True
        self._report_growth(tick, rows, start)
        if status:
            entries = StateReader.entries(payload, StateReader.message(payload, self.keys.run_id), self.codec)
            self.rejections.add(key, agent.fault(status, entries))
        else:
            self._send(tick, self.reply[: self.read[1]].tobytes())
        return True

    def _old(self, key: str, tick: int) -> None:
        """A state message of a tick not after the last one answered."""
        if tick == self.last_tick and self.last_reply:
            # the env server sent it again: our answer is what it lacks, or another's is
            self.log.warning("the state of tick %d came again; answering it again", tick)
            self.bus.publish(self.action_key, self.last_reply)
        else:
            self.rejections.add(key, "stale tick")

    def _send(self, tick: int, reply: bytes) -> None:
        """Answer ``tick`` with action message ``reply``."""
        self.last_tick, self.last_reply = tick, reply
        self.bus.publish(self.action_key, reply)

    def _answers(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The buffers a tick of ``n`` entries answers in (ACTION_COLUMNS' types), kept
        from tick to tick: the answer copies them into its message."""
        if self.answers is None or len(self.answers[0]) != n:
            self.answers = np.empty(n, ACTION_COLUMNS["actions"]), np.empty(n, ACTION_COLUMNS["entries"])
            self.reply = np.zeros(self.answer.size(n), np.uint8)
            self.tick_message = None  # bound to the buffers it answers in
        return self.answers

    def _learn(
        self,
        entries: Entries,
        parts: list[tuple[TrialAgent, np.ndarray]],
        joint: list[np.ndarray | None],
        actions: np.ndarray,
        sizes: np.ndarray,
    ) -> str:
        """Each agent's entries to it, their actions and table sizes to ``actions`` and
        ``sizes``; returns "", or the fault of a tick that changed nothing."""
        if len(parts) == 1:  # check and learn in one call: each call has a fixed cost
            ((agent, mine),) = parts
            return agent.observe(entries, mine, joint[0], actions, sizes)
        # every agent checks its entries before any learns: a bad tick changes nothing
        fault = next(filter(None, (agent.check(entries, mine) for agent, mine in parts)), "")
        if not fault:
            for (agent, mine), u in zip(parts, joint):
                agent.learn(entries, mine, u, actions, sizes)
        return fault

    def _report_growth(self, tick: int, rows: list[int], start: float) -> None:
        """Log each agent whose Q-tables grew in ``tick`` from ``rows`` rows, with how long
        the tick took since ``start``."""
        for agent, before in zip(self.agents, rows):
            if agent.capacity != before:
                took = time.monotonic() - start
                self.log.log(
                    logging.WARNING if took >= SLOW else logging.INFO,
                    "its %s Q-tables grew to %d rows in tick %d, which took %.1f s",
                    agent.algorithm, agent.capacity, tick, took,
                )  # fmt: skip

    def _parts(self, trials: np.ndarray) -> list[tuple[TrialAgent, np.ndarray]]:
        """Each agent (one per algorithm) with the positions of its entries in the tick.

        Raises:
            ProtocolError: an entry of no algorithm's trial.
        """
        if len(self.agents) == 1:  # the agent's own check tells a trial out of range
            if len(self.every) != len(trials):
                self.every = np.arange(len(trials))
            return [(self.agents[0], self.every)]
        which = (trials.astype(np.int64) - self.first) // self.period
        parts = [(agent, np.flatnonzero(which == a)) for a, agent in enumerate(self.agents)]
        if sum(len(mine) for _, mine in parts) != len(trials):
            raise ProtocolError("unknown or finished trial")
        return parts

    def _joint(self, msg: dict, n: int) -> np.ndarray:
        """The (n, agents) joint actions u_{k-1} that led to the ``n`` entries of MAQL's
        trials, in entry order.

        Raises:
            ProtocolError: the message has none, or not one valid action per agent and entry.
        """
        joint = np.frombuffer(field(msg, "joint", bytes), np.uint8)
        if len(joint) != n * self.n_agents or (n and joint.max() >= self.radix):
            raise ProtocolError("bad joint actions")
        return joint.reshape(n, self.n_agents)
