"""The environment server: owns the concrete states and steps them in lockstep.

One tick: publish every in-flight trial's objects, last reward and done flag on
``state``; wait until each agent node has answered on its own ``action/<id>`` key;
apply the joint actions. A trial whose episode ended is sent once more with its done
flag so the agents learn from the last transition; their answer carries their
Q-table sizes, and the episode's result goes to the orchestrator. While episodes run,
a result message with no entries goes out every ``HEARTBEAT`` seconds, so an episode
longer than the orchestrator's timeout (uncapped learning on a large map) is told
apart from a server that has stopped stepping.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from moomdp.core.config import RunConfig
from moomdp.core.evaluation_starts import EvaluationStarts
from moomdp.core.protocol import (
    ACTION_COLUMNS,
    MAX_PAYLOAD,
    ProtocolError,
    columns,
    decode,
    encode,
    field,
    int_row,
)
from moomdp.core.schedule import trial_schedule
from moomdp.core.step_messages import AnswerSchema, StateSchema
from moomdp.runtime.bus import Bus
from moomdp.runtime.component import Participant, RunError
from moomdp.runtime.episode import (
    ACTION_FAULTS,
    Environments,
    action_fault,
    joint_actions,
    move_table,
    take_answer,
)

HEARTBEAT = 1.0
"""Seconds between the empty result messages that show the server is stepping."""
VIEW_EVERY = 0.05
"""Seconds between the state messages copied to ``view`` for viewers (``moomdp watch``)."""
RESEND = 1.0
"""Seconds a tick waits for its last action before its state goes out again, to every
agent (those that answered answer the same again): a message lost on the way then
costs a second instead of the run. Each further wait for the same tick is twice the
last (resends after 1, 3, 7, 15 s...): answers that are only late, such as those of
DQL's agents growing their gigabyte Q-tables at the same tick, get a few resends, not
one a second."""


class TrialHandle:
    """What the server keeps per trial: its slot in :class:`Environments`."""

    def __init__(self, envs: Environments, slot: int) -> None:
        self.envs, self.slot = envs, slot

    def snapshot(self) -> dict:
        return self.envs.snapshot(self.slot)

    def restore(self, snap: dict) -> None:
        self.envs.restore(self.slot, snap)


class EnvServer(Participant):
    """Hosts the environments of every trial in flight."""

    role = ident = "env-server"

    def __init__(self, bus: Bus, run_id: str, timeout: float = 30.0, state_dir: Path | None = None) -> None:
        super().__init__(bus, run_id, timeout, state_dir)
        self.active: dict[int, int] = {}  # trial -> slot, of an episode in flight or ending
        # trial -> its next episode (episode, evaluation, cap, place), started the moment the
        # one in flight ends, without waiting for the orchestrator
        self.queued: dict[int, tuple[int, bool, int, int]] = {}
        self.tick_no = 0
        self.in_tick = np.zeros(0, np.int64)  # the slots sent in this tick, in entry order
        self.replies: set[str] = set()  # the agents that have answered this tick
        self.deadline = 0.0
        self.heartbeat = 0.0
        self.state_msg, self.sent_at = b"", 0.0  # this tick's state and when it went out, for RESEND
        self.next_view = 0.0  # when the next state goes to the viewers too
        self.waited = 0.0  # seconds after sent_at at which the state goes out again
        self.resent_tick = -1  # the last tick sent again: its agents' second answers are expected
        # Both are streams (see Bus.subscribe): the orchestrator sends episode commands
        # only once the configuration, a checkpoint or a rollback it waits on is acked,
        # so nothing they could overtake matters to them.
        bus.subscribe(self.keys.episodes, self._on_episodes, stream=True)
        bus.subscribe(self.keys.actions, self._on_action, stream=True)

    def configure(self, config: RunConfig) -> None:
        domain = config.domain_model
        self.agents = config.agent_ids
        # per agent: its row in the tick's buffers, its actions' range and its answers' schema
        self.answering = {
            r.id: (a, r.n_actions, AnswerSchema(config.run_id, r.id)) for a, r in enumerate(config.roles)
        }
        starts = EvaluationStarts(domain, config.seed, config.eval_starts) if config.eval_starts else None
        self.schedule = trial_schedule(config)
        self.envs = Environments(
            domain, config.gamma, config.seed, config.first_trial, config.slots, config.trials, starts,
            config.observes_joint,
        )  # fmt: skip
        self.moves = move_table(config.roles, len(domain.agents))
        self.schema = StateSchema(config.run_id, self.envs.codec)
        # buffers of a tick: the agents' actions and table sizes, the joint actions, the entries that ended
        self.reply_actions = np.zeros((len(config.roles), config.slots), np.uint8)
        self.reply_sizes = np.zeros((len(config.roles), config.slots), np.uint32)
        self.joint = np.zeros((config.slots, len(domain.agents)), np.int64)
        self.ended = np.zeros(config.slots, np.int64)

    def new_trial(self, trial: int) -> TrialHandle:
        slot = trial - self.config.first_trial
        self.envs.new_trial(slot)
        return TrialHandle(self.envs, slot)

    def rewind(self, tick_base: int) -> None:
        self.active, self.queued, self.in_tick, self.replies = {}, {}, np.zeros(0, np.int64), set()
        self.tick_no = tick_base

    def _on_episodes(self, key: str, payload: bytes) -> None:
        if self.config is None:
            self.rejections.add(key, "episodes before the configuration")
            return
        try:
            msg = decode(payload, "episodes", self.keys.run_id)
            commands = [int_row(c, 4, "episode command") for c in field(msg, "trials", tuple)]
            last: dict[int, tuple[int, int]] = {}  # trial -> (last episode given, how many not over)
            for trial, episode, evaluation, cap in commands:
                if trial not in self.config.trial_numbers or trial in self.released:
                    raise ProtocolError("unknown or finished trial")
                if evaluation not in (0, 1) or cap < 0 or episode >= len(self.schedule):
                    raise ProtocolError("bad episode command")
                if trial not in last:
                    given = self.envs.episode[trial - self.config.first_trial] if trial in self.trials else -1
                    queued = self.queued.get(trial)
                    last[trial] = (queued[0], 2) if queued else (given, int(trial in self.active))
                given, open_ = last[trial]
                if given + 1 != episode or open_ == 2:  # one episode ahead at most
                    raise ProtocolError("episode out of order")
                last[trial] = (episode, open_ + 1)
        except ProtocolError as exc:
            self.rejections.add(key, exc.reason)
            return
        for trial, episode, evaluation, cap in commands:
            if trial not in self.trials:
                self.trials[trial] = self.new_trial(trial)
            start = (episode, bool(evaluation), cap, self.schedule[episode].place)
            if trial in self.active:
                self.queued[trial] = start
            else:
                self.envs.start(self.trials[trial].slot, *start)
                self.active[trial] = self.trials[trial].slot
        if not len(self.in_tick):
            self._publish_tick()

    def _publish_tick(self) -> None:
        slots = np.fromiter(self.active.values(), np.int64, len(self.active))
        if len(slots):
            self._publish(slots, self.envs.state_message(self.schema, self.tick_no + 1, slots))
        else:
            self.in_tick = slots

    def _publish(self, slots: np.ndarray, state: bytes) -> None:
        """Send the next tick's state message ``state``, whose entries are the trials ``slots``."""
        self.in_tick, self.state_msg = slots, state
        self.tick_no += 1
        self.replies = set()
        self.sent_at, self.waited = time.monotonic(), RESEND
        self.deadline = self.sent_at + self.timeout
        self.bus.publish(self.keys.state, state)
        if self.sent_at >= self.next_view:  # viewers get a frame's worth, never holding a tick back
            self.next_view = self.sent_at + VIEW_EVERY
            self.bus.publish(self.keys.view, state, droppable=True)

    def _on_action(self, key: str, payload: bytes) -> None:
        agent = key.rsplit("/", 1)[-1]
        answering = self.answering.get(agent) if self.config is not None else None
        if answering is not None and self._take(agent, answering, payload):
            return
        try:
            if answering is None:
                raise ProtocolError("unknown agent")
            msg = decode(payload, "action", self.keys.run_id)
            if field(msg, "agent", str) != agent:
                raise ProtocolError("agent differs from its key")
            tick = field(msg, "tick", int)
            if tick == self.resent_tick and (tick != self.tick_no or agent in self.replies):
                return  # a second answer, to the state sent again
            if tick != self.tick_no or not len(self.in_tick):
                raise ProtocolError("stale tick")
            if agent in self.replies:
                raise ProtocolError("duplicate")
            reply = columns(msg, ACTION_COLUMNS)
            if len(reply["actions"]) != len(self.in_tick):
                raise ProtocolError("entries do not match the tick")
            fault = action_fault(reply["actions"], self.in_tick, self.envs.done, answering[1])
            if fault:
                raise ProtocolError(ACTION_FAULTS[fault])
        except ProtocolError as exc:
            self.rejections.add(key, exc.reason)
            return
        row, n = answering[0], len(self.in_tick)
        self.reply_actions[row, :n], self.reply_sizes[row, :n] = reply["actions"], reply["entries"]
        self._answered(agent)

    def _take(self, agent: str, answering: tuple[int, int, AnswerSchema], payload: bytes) -> bool:
        """Take ``agent``'s answer ``payload`` to this tick in one compiled call
        (:func:`take_answer`), or return False with nothing changed for an answer that
        the Python reader must read: the two give every answer the same outcome."""
        if agent in self.replies or not len(self.in_tick) or len(payload) > MAX_PAYLOAD:
            return False
        row, limit, schema = answering
        taken = take_answer(
            np.frombuffer(payload, np.uint8), schema.names, schema.ends, schema.form, self.tick_no,
            self.in_tick, self.envs.done, limit, self.reply_actions[row], self.reply_sizes[row],
        )  # fmt: skip
        if taken:
            self._answered(agent)
        return taken

    def _answered(self, agent: str) -> None:
        """``agent``'s answer to this tick is in its rows of the tick's buffers."""
        self.replies.add(agent)
        if len(self.replies) == len(self.agents):
            if self.resent_tick == self.tick_no:
                late = time.monotonic() - self.sent_at
                self.log.warning("every action of tick %d in, %.1f s after its state", self.tick_no, late)
            self._advance()

    def _advance(self) -> None:
        slots, e = self.in_tick, self.envs
        n = len(slots)
        replies, joint, ended = self.reply_actions[:, :n], self.joint[:n], self.ended[:n]
        if len(self.active) == n:  # no trial joined in the tick: the next one has the same entries
            state = e.advance(self.schema, self.tick_no + 1, slots, replies, self.moves, joint, ended)
            if state:
                self._publish(slots, state)
                return
        n_ended = joint_actions(replies, slots, e.done, self.moves, joint, ended)
        results, following = [], []  # following: ended trials whose next episode is queued
        for i in ended[:n_ended].tolist():
            s = int(slots[i])
            entries = int(self.reply_sizes[:, i].sum()) / len(self.agents)
            trial = s + e.first
            results.append(
                [trial, int(e.episode[s]), int(e.step[s]), float(e.ret[s]), float(e.discounted[s]), entries]
            )
            if trial in self.queued:
                following.append(trial)
            else:
                del self.active[trial]
        e.act(slots, joint)
        for trial in following:  # after act, which steps only the episodes running before it
            e.start(self.active[trial], *self.queued.pop(trial))
        if results:
            self.bus.publish(self.keys.result, encode("result", self.keys.run_id, trials=results))
        self._publish_tick()

    def tick(self, now: float) -> None:
        super().tick(now)
        if len(self.in_tick) and now - self.heartbeat >= HEARTBEAT:
            self.heartbeat = now
            self.bus.publish(self.keys.result, encode("result", self.keys.run_id, trials=[]))
        if len(self.in_tick) and now - self.sent_at >= self.waited:
            missing = ", ".join(a for a in self.agents if a not in self.replies)
            self.log.warning(
                "no action from %s for tick %d in %g s; sending its state again",
                missing, self.tick_no, self.waited,
            )  # fmt: skip
            self.waited, self.resent_tick = 2 * self.waited + RESEND, self.tick_no  # the gap doubles
            self.bus.publish(self.keys.state, self.state_msg)
        if len(self.in_tick) and now > self.deadline:
            missing = [a for a in self.agents if a not in self.replies]
            raise RunError(
                f"env-server: no action from {', '.join(missing)} for tick {self.tick_no} "
                f"within {self.timeout:g} s"
            )
