"""The environments of every trial the env server runs: each trial's base state, its
generator and the episode in progress, kept in arrays of object codes (the state as
it goes on the wire) so one compiled call steps all the trials of a tick."""

from __future__ import annotations

import random
from collections.abc import Sequence

import numpy as np

from moomdp.core import mt19937
from moomdp.core.algorithms import Role
from moomdp.core.compiled import kernel
from moomdp.core.domain import DOES_NOT_ACT, Domain
from moomdp.core.evaluation_starts import EvaluationStarts
from moomdp.core.protocol import NO_ACTION, RUNNING, TERMINAL, TRUNCATED
from moomdp.core.seeding import generator
from moomdp.core.state_message import StateSchema, write

NO_JOINT_FIELD = np.zeros(0, np.uint8)
"""The joint actions of a state message without them."""


class Environments:
    """The trials ``first, first + 1, ...`` of a run, one slot each; slot s is trial
    ``first + s % period`` of its algorithm (``period``: the trials of each).

    A trial's generator ``(seed, trial, "env")`` draws the base state first, then each
    episode's start and whatever the domain draws while it runs (nature's moves, rules
    with probability below 1), so the states depend only on the episode sequence.

    With ``starts``, an evaluation episode starts from one of those fixed starts
    instead, and the trial's generator draws nothing for it.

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
        self.object_bytes = tuple(a.view(np.uint8) for a in self.classes)  # as state_message.write takes them
        self.message = np.zeros(0, np.uint8)  # where a state message is written, made at the first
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

    def state_message(
        self, schema: StateSchema, tick: int, slots: np.ndarray, joint: np.ndarray | None
    ) -> bytes:
        """The state message of ``tick`` for the trials ``slots``, in order (with the
        joint actions ``joint``, (entries, agents), of a run that publishes them)."""
        if not len(self.message):
            n, per_entry = len(self.done), sum(a.shape[1] for a in self.object_bytes)
            most = schema.size(n, per_entry, n * len(self.domain.agents))  # joint actions too
            self.message = np.zeros(most, np.uint8)
        joint_field = NO_JOINT_FIELD if joint is None else joint.reshape(-1)
        length = write(
            schema.pieces, schema.piece_ends, tick, slots, self.first, self.episode, self.step,
            self.evaluation, self.done, self.reward, self.object_bytes, joint_field, joint is not None,
            self.message,
        )  # fmt: skip
        return self.message[:length].tobytes()

    def act(self, slots: np.ndarray, joint: np.ndarray) -> None:
        """Apply joint action ``joint[i]`` (an action per agent, or ``DOES_NOT_ACT``) in
        each trial ``slots[i]`` whose episode is running."""
        n = len(slots)
        rewards, terminal = self.step_reward[:n], self.step_terminal[:n]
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
