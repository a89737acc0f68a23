"""The environments of every trial the env server runs: each trial's base state, its
generator and the episode in progress, kept in arrays of object codes (the state as
it goes on the wire) so one compiled call steps all the trials of a tick."""

from __future__ import annotations

import random
from collections.abc import Callable, Sequence

import numpy as np

from moomdp.core import mt19937
from moomdp.core.algorithms import Role
from moomdp.core.compiled import kernel, kernel_with
from moomdp.core.domain import DOES_NOT_ACT, Domain
from moomdp.core.evaluation_starts import EvaluationStarts
from moomdp.core.protocol import NO_ACTION, RUNNING, TERMINAL, TRUNCATED
from moomdp.core.seeding import generator
from moomdp.core.step_messages import ANSWER_COLUMN, ANSWER_TICK, SIZE_BYTES, StateSchema, read_answer, write


class Environments:
    """The trials ``first, first + 1, ...`` of a run, one slot each; slot s is trial
    ``first + s % period`` of its algorithm (``period``: the trials of each).

    A trial's generator ``(seed, trial, "env")`` draws the base state first, then each
    episode's start and whatever the domain draws while it runs (nature's moves, rules
    with probability below 1), so the states depend only on the episode sequence.

    With ``starts``, an evaluation episode starts from one of those fixed starts
    instead, and the trial's generator draws nothing for it. The entries of the slots
    that ``observes_joint`` marks carry the joint action that led to their state, for a
    learner over joint actions (MAQL).

    The transition is the domain's compiled one when it has one, else its ``step`` on
    the decoded state of each trial.
    """

    def __init__(
        self,
        domain: Domain,
        gamma: float,
        seed: int,
        first: int,
        slots: int,
        period: int,
        starts: EvaluationStarts | None = None,
        observes_joint: np.ndarray | None = None,
    ) -> None:
        self.domain, self.gamma, self.seed, self.first, self.period = domain, gamma, seed, first, period
        self.starts = starts
        self.codec = codec = domain.codec()
        self.dynamics = domain.coded(codec)
        self.rngs: list[random.Random | None] = [None] * slots
        # a compiled transition that draws continues the generators as streams: between
        # episodes the generator of a slot is its stream, and rngs[slot] is stale
        self.streams = self.dynamics is not None and self.dynamics.draws
        self.mt, self.pos = mt19937.streams(slots if self.streams else 0)
        self.base: list[dict | None] = [None] * slots
        # each class's objects as on the wire, per slot
        self.objects = {name: np.zeros((slots, n), codec.dtype[name]) for name, n in codec.counts.items()}
        self.classes = tuple(self.objects.values())  # the same arrays, in class order
        self.episode = np.full(slots, -1, np.int64)
        self.step = np.zeros(slots, np.int64)
        self.cap = np.zeros(slots, np.int64)
        self.done = np.full(slots, TERMINAL, np.int64)
        self.evaluation = np.zeros(slots, np.bool_)
        self.reward = np.zeros(slots)
        self.ret = np.zeros(slots)
        self.discounted = np.zeros(slots)
        self.object_bytes = tuple(a.view(np.uint8) for a in self.classes)  # as step_messages.write takes them
        self.message = np.zeros(0, np.uint8)  # where a state message is written, made at the first
        self.observes_joint = np.zeros(slots, np.bool_) if observes_joint is None else observes_joint
        self.publish_joint = bool(self.observes_joint.any())
        # per slot, the joint action that led to its current state
        self.last_joint = np.zeros((slots, len(domain.agents)), np.uint8)
        # a tick's transitions: each entry's reward and whether it ended in a terminal state
        self.step_reward = np.zeros(slots)
        self.step_terminal = np.zeros(slots, np.bool_)

    def new_trial(self, slot: int) -> None:
        """Draw trial ``slot``'s base state from its fresh generator."""
        rng = self.rngs[slot] = generator(self.seed, self.first + slot % self.period, "env")
        self.base[slot] = self.domain.base_state(rng)
        self._keep(slot)
        self.episode[slot], self.done[slot] = -1, TERMINAL

    def _rng(self, slot: int) -> random.Random:
        """Trial ``slot``'s generator, where it is."""
        if self.streams:
            self.rngs[slot] = mt19937.generator_of(self.mt, self.pos, slot)
        return self.rngs[slot]

    def _keep(self, slot: int) -> None:
        """Hand trial ``slot``'s generator back to its stream, if the transition draws."""
        if self.streams:
            mt19937.load(self.mt, self.pos, slot, self.rngs[slot].getstate())

    def start(self, slot: int, episode: int, evaluation: bool, cap: int, place: int = 0) -> None:
        """Begin episode ``episode`` of trial ``slot`` (cap 0: no step cap), the
        ``place``-th episode of its evaluation if it is one."""
        if episode != self.episode[slot] + 1 or self.done[slot] == RUNNING:
            raise ValueError(
                f"trial {self.first + slot}: episode {episode} does not follow {self.episode[slot]}"
            )
        resume = self.domain.resumes_after_evaluation and self.evaluation[slot] and not evaluation
        ended = self.done[slot]
        if evaluation and self.starts is not None:
            self._store(slot, self.starts.start(self.first + slot % self.period, episode, place))
        elif resume:
            pass  # where the evaluation stopped
        else:
            self._store(slot, self.domain.episode_start(self.base[slot], self._rng(slot)))
            self._keep(slot)
        self.episode[slot], self.evaluation[slot], self.cap[slot] = episode, evaluation, cap
        self.step[slot] = 0
        self.reward[slot] = self.ret[slot] = self.discounted[slot] = 0.0
        self.done[slot] = TERMINAL if resume and ended == TERMINAL else RUNNING

    def _store(self, slot: int, state: dict) -> None:
        for name, codes in self.codec.code(state).items():
            self.objects[name][slot] = codes

    def state(self, slot: int) -> dict:
        """Trial ``slot``'s current state, decoded (attribute lists)."""
        decoded = self.codec.attributes({name: a[slot].tolist() for name, a in self.objects.items()})
        return {name: [list(o) for o in objs] for name, objs in decoded.items()}

    def snapshot(self, slot: int) -> dict:
        """Between episodes: which one was last, and the generator (and, for a domain
        that resumes after an evaluation, how and where the last one ended)."""
        snap = {"episode": int(self.episode[slot]), "rng": self._rng(slot).getstate()}
        if self.domain.resumes_after_evaluation:
            snap["ended"] = [int(self.done[slot]), bool(self.evaluation[slot])]
            snap["objects"] = {name: codes[slot].tolist() for name, codes in self.objects.items()}
        return snap

    def restore(self, slot: int, snap: dict) -> None:
        self.new_trial(slot)
        self.rngs[slot].setstate(snap["rng"])
        self._keep(slot)
        self.episode[slot] = snap["episode"]
        if self.domain.resumes_after_evaluation:
            self.done[slot], self.evaluation[slot] = snap["ended"]
            for name, codes in snap["objects"].items():
                self.objects[name][slot] = codes

    def _message_buffer(self, schema: StateSchema) -> np.ndarray:
        """Where a state message is written: room for one of every slot."""
        if not len(self.message):
            n, per_entry = len(self.done), sum(a.shape[1] for a in self.object_bytes)
            self.message = np.zeros(schema.size(n, per_entry, self.last_joint.size), np.uint8)
        return self.message

    def state_message(self, schema: StateSchema, tick: int, slots: np.ndarray) -> bytes:
        """The state message of ``tick`` for the trials ``slots``, in order."""
        length = write(
            schema.pieces, schema.piece_ends, tick, slots, self.first, self.episode, self.step,
            self.evaluation, self.done, self.reward, self.object_bytes, self.last_joint, self.observes_joint,
            self.publish_joint, self._message_buffer(schema),
        )  # fmt: skip
        return self.message[:length].tobytes()

    def advance(
        self, schema: StateSchema, tick: int, slots: np.ndarray, replies: np.ndarray, moves: np.ndarray,
        joint: np.ndarray, ended: np.ndarray,
    ) -> bytes:  # fmt: skip
        """The tick after one in which every trial ``slots`` ran, in one compiled call:
        the joint actions of the nodes' ``replies`` (see :func:`joint_actions`), the step
        (:meth:`act`) and the state message of tick ``tick`` for the same trials. Returns
        the message; or, with nothing changed but ``joint`` and ``ended``, b"" if an
        episode had ended (or the domain has no compiled transition)."""
        if self.dynamics is None:
            return b""
        d = self.dynamics
        length = compiled_advance(d.kernel)(
            replies, slots, moves, joint, ended, self.classes, self.step_reward, self.step_terminal, self.mt,
            self.pos, d.tables, self.gamma, self.step, self.cap, self.done, self.reward, self.ret,
            self.discounted, self.last_joint, self.observes_joint, self.publish_joint, schema.pieces,
            schema.piece_ends, tick, self.first, self.episode, self.evaluation, self.object_bytes,
            self._message_buffer(schema),
        )  # fmt: skip
        return self.message[:length].tobytes()

    def act(self, slots: np.ndarray, joint: np.ndarray) -> None:
        """Apply joint action ``joint[i]`` (an action per agent, or ``DOES_NOT_ACT``) in
        each trial ``slots[i]`` whose episode is running (and keep it, where the next
        entry carries it)."""
        n = len(slots)
        rewards, terminal = self.step_reward[:n], self.step_terminal[:n]
        if self.publish_joint:
            running = np.flatnonzero(self.done[slots] == RUNNING)
            self.last_joint[slots[running]] = joint[running]
        if self.dynamics is not None:
            d = self.dynamics
            d.kernel(slots, joint, self.done, self.classes, rewards, terminal, self.mt, self.pos, d.tables)
        else:
            for i, s in enumerate(slots.tolist()):
                if self.done[s] != RUNNING:
                    continue
                state = self.state(s)
                actions = [None if u == DOES_NOT_ACT else u for u in joint[i].tolist()]
                rewards[i] = self.domain.step(state, actions, self.rngs[s])
                terminal[i] = self.domain.terminal(state)
                self._store(s, state)
        record(
            slots, rewards, terminal, self.gamma, self.step, self.cap, self.done, self.reward, self.ret,
            self.discounted,
        )  # fmt: skip


@kernel(inline=True)  # into the fused engine's loop; the env server calls it from Python
def record(slots, rewards, terminal, gamma, step, cap, done, reward, ret, discounted):  # fmt: skip
    """Count each running entry's step, its reward and returns, and whether it ended."""
    for i in range(len(slots)):
        s = slots[i]
        if done[s] != RUNNING:
            continue
        r = rewards[i]
        discounted[s] += gamma ** np.float64(step[s]) * r
        ret[s] += r
        reward[s] = r
        step[s] += 1
        if terminal[i]:
            done[s] = TERMINAL
        elif cap[s] and step[s] >= cap[s]:
            done[s] = TRUNCATED


def move_table(roles: Sequence[Role], n_agents: int) -> np.ndarray:
    """What each node's action moves: ``table[a, u, k]`` is agent k's action when node a
    sends u, or ``DOES_NOT_ACT``; the ``moves`` of :func:`joint_actions`."""
    width = max(r.n_actions for r in roles)
    table = np.full((len(roles), width, n_agents), DOES_NOT_ACT, np.int64)
    for a, role in enumerate(roles):
        for u in range(role.n_actions):
            for agent, move in role.moves(u):
                table[a, u, agent] = move
    return table


@kernel(inline=True)  # into the fused engine's loop; the env server calls it from Python
def joint_actions(replies, slots, done, moves, joint, ended) -> int:  # fmt: skip
    """Each running entry's joint action from the nodes' action bytes ``replies``
    (node, entry): node ``a``'s action ``u`` is action ``moves[a, u, k]`` of agent
    ``k``, or moves none of it (``DOES_NOT_ACT``); an agent no node moves does not act.
    The entries whose episode is over go to ``ended``, in order; returns how many."""
    n_ended = 0
    for i in range(len(slots)):
        joint[i, :] = DOES_NOT_ACT
        if done[slots[i]] == RUNNING:
            for a in range(len(replies)):
                u = replies[a, i]
                for k in range(moves.shape[2]):
                    if moves[a, u, k] != DOES_NOT_ACT:
                        joint[i, k] = moves[a, u, k]
        else:
            ended[n_ended] = i
            n_ended += 1
    return n_ended


ACTION_FAULTS = ("", "action out of range", "action for an episode that is over")


@kernel
def action_fault(actions, slots, done, limit) -> int:  # fmt: skip
    """0 if one agent's ``actions`` are in range for the running entries and
    ``NO_ACTION`` for the ones whose episode is over, else the ``ACTION_FAULTS`` index."""
    for i in range(len(slots)):
        if done[slots[i]] == RUNNING:
            if actions[i] >= limit:
                return 1
        elif actions[i] != NO_ACTION:
            return 2
    return 0


@kernel
def take_answer(p, names, ends, form, tick, slots, done, limit, actions, sizes) -> bool:  # fmt: skip
    """Take an agent's action message ``p`` (its :class:`AnswerSchema`'s ``names``,
    ``ends`` and ``form``) as its answer to tick ``tick`` of the trials ``slots``: if
    the compiled reader reads it (:func:`read_answer`), it is of that tick, has an entry
    per trial and no :func:`action_fault`, its columns go to ``actions`` and ``sizes``
    and it returns True; else False, with nothing changed, for the Python reader."""
    spans = np.empty((len(ends), 2), np.int64)
    n = read_answer(p, names, ends, form, spans)
    if n != len(slots) or spans[ANSWER_TICK, 0] != tick:
        return False
    at = spans[ANSWER_COLUMN, 0]
    given = p[at : at + n]
    if action_fault(given, slots, done, limit):
        return False
    actions[:n] = given
    at = spans[ANSWER_COLUMN + 1, 0]
    sizes.view(np.uint8)[: SIZE_BYTES * n] = p[at : at + SIZE_BYTES * n]
    return True


def _advance_keyed_by(identity: str) -> Callable:
    """:func:`advance <compiled_advance>`'s Python function, its closure holding ``identity``."""

    def advance(
        replies, slots, moves, joint, ended, classes, step_reward, step_terminal, mt, pos, tables, gamma,
        step, cap, done, reward, ret, discounted, last_joint, observes, with_joint, pieces, piece_ends, tick,
        first, episode, evaluation, object_bytes, out,
    ):  # fmt: skip
        """See :meth:`Environments.advance`; returns the message's length, 0 for none.
        ``step_kernel``, the domain's, is a global (see :func:`compiled_advance`)."""
        identity  # noqa: B018 - a value of the closure, so a part of the disk cache's key
        if joint_actions(replies, slots, done, moves, joint, ended):
            return 0
        if with_joint:
            for i in range(len(slots)):
                last_joint[slots[i], :] = joint[i, :]
        step_kernel(slots, joint, done, classes, step_reward, step_terminal, mt, pos, tables)  # noqa: F821
        record(slots, step_reward, step_terminal, gamma, step, cap, done, reward, ret, discounted)
        return write(
            pieces, piece_ends, tick, slots, first, episode, step, evaluation, done, reward, object_bytes,
            last_joint, observes, with_joint, out,
        )  # fmt: skip

    return advance


def compiled_advance(step_kernel: Callable) -> Callable:
    """:meth:`Environments.advance`'s kernel, compiled with the domain's ``step_kernel``."""
    return kernel_with(_advance_keyed_by, step_kernel)
