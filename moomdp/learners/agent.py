"""One agent's learners of one algorithm over all the trials its node runs: κ, the
learner and the transitions it waits to learn from, per trial slot (trial number minus
the first of the algorithm's trials on the wire). :class:`LearningAgent` is a built-in
learner in compiled kernels, :class:`HostedAgent` a learner of your own
(:mod:`moomdp.learners.learner`); both check a tick's entries the same way first.

A tick's entries go through two compiled steps: :func:`check_entries`, which refuses a
tick with an entry that is not the next one of a known trial before anything changes,
then :func:`learn_entries`: per entry κ, the update of the last transition, and the
next action, with each trial's own rows (:mod:`moomdp.learners.qtable`) and generator
(:mod:`moomdp.core.mt19937`), so a trial's numbers depend on nothing but its own
observations. Both take the positions of the agent's entries in the tick, so a node
whose run holds several algorithms hands each agent its own without copying them, and
has every agent check before any learns. A node with one learner makes both steps one
call, :func:`observe_entries`, as each call has a fixed cost.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from moomdp.core import mt19937
from moomdp.core.algorithms import roles
from moomdp.core.codec import StateCodec
from moomdp.core.compiled import FLOAT, INT, VOID, Group, array, bind, kernel
from moomdp.core.config import RunConfig
from moomdp.core.domain import RANK_SHIFT, SIGHT_SEEN, UNSEEN_RANK
from moomdp.core.protocol import NO_ACTION, RUNNING, TERMINAL, TRUNCATED
from moomdp.core.seeding import generator, numpy_generator
from moomdp.core.step_messages import TICK, UNREAD, AnswerSchema, StateSchema, entries, read, write_answer
from moomdp.learners import dooq, listed, qlearning, targeted
from moomdp.learners.learner import Learner, LearnerError, Observation, Setting
from moomdp.learners.qtable import EMPTY, TABLE, QTable, add, find

# columns of LearningAgent.track: the last (episode, step) observed, the (s̃, a) still
# to learn from (PREV_ROW EMPTY: none), the last tick with an entry of the trial (a
# second entry in one tick is a duplicate), and the targeted-action labels of s̃
# (maql-actions-by-object)
EPISODE, STEP, PREV_ROW, PREV_ACTION, SEEN, PREV_LABELS = range(6)
# LearningAgent.layout, per viewpoint one row per class in key order: its first and
# past-last columns among all the objects, and how κ lists them: in id order, as a multiset
# (sorted), and under partial observability also as a multiset whose equal ranks stay
# in id order, or in id order with the unseen ones last (the own-class-unseen-last quirk)
START, END, ABSTRACT = range(3)
IN_ORDER, MULTISET, TIES_BY_ID, SEEN_FIRST = range(4)
# Settings.quirks: the kernels' switches for moomdp.core.algorithms.QUIRKS, but for
# own-class-unseen-last, which is the SEEN_FIRST layout
FIRST_VISIT, CACHE_ON_PRIOR_TIE, BLIND_RANDOM, FIRST_AGENT_LEARNS, BY_OBJECT, BY_NAME, IN_EVALUATIONS = (
    1 << bit for bit in range(7)
)
QUIRK_BITS = {
    "first-visit-reward": FIRST_VISIT,
    "cache-on-prior-tie": CACHE_ON_PRIOR_TIE,
    "blind-moves-at-random": BLIND_RANDOM,
    "maql-first-agent-learns": FIRST_AGENT_LEARNS,
    "maql-actions-by-object": BY_OBJECT,
    "saql-updates-by-name": BY_NAME,
    "maql-learns-in-evaluations": IN_EVALUATIONS,
}
OWN_QUIRKS = {
    "maql-actions-by-object": "maql", "saql-updates-by-name": "saql", "maql-learns-in-evaluations": "maql",
}  # fmt: skip
"""The quirks of one learner only: the others run without them."""
# what check_entries returns for a bad entry, as (index + 1) * len(FAULTS) + fault
FAULTS = (
    "",
    "unknown or finished trial",
    "duplicate trial",
    "bad state entry",
    "step out of sequence",
    "bad objects",
)
N_FAULTS, BAD_OBJECTS = len(FAULTS), 5
OPTIMISTIC, Q_LEARNING, RANDOM = 0, 1, 2
RULE = {
    "dooq": OPTIMISTIC, "dql": OPTIMISTIC, "iql": Q_LEARNING, "maql": Q_LEARNING, "saql": Q_LEARNING,
    "random": RANDOM,
}  # fmt: skip
"""Each built-in learner's update rule (RANDOM: no table, every action at random)."""
NO_JOINT = np.zeros((0, 0), np.uint8)
"""The joint actions of a learner that takes none: read-only, as those read from a state
message are, so that both take the same compiled kernels (numba compiles a read-only
array's callers apart from a writable one's)."""
NO_JOINT.flags.writeable = False
CODE = np.dtype(np.uint16)
"""The object codes the kernels take: every class as two bytes, wide enough for every
size a configuration accepts, so the kernels compiled ahead of time serve them all."""


class Entries(NamedTuple):
    """A tick's entries, one per trial, as the state message's columns: ``objects`` is
    (n, objects) codes of dtype :data:`CODE`, every class's objects, class after class
    in the domain's order."""

    trials: np.ndarray
    episode: np.ndarray
    step: np.ndarray
    evaluation: np.ndarray
    reward: np.ndarray
    done: np.ndarray
    objects: np.ndarray


class Settings(NamedTuple):
    """What the kernels read of a built-in learner."""

    rule: int
    """OPTIMISTIC (DOO-Q's update and policy cache), Q_LEARNING (with ``alpha``) or
    RANDOM (no table: every action at random)."""
    n_moves: int
    """The range of the action it sends."""
    place: int
    """Its agent's place value in a joint action's index (MAQL; else 1)."""
    radix: int
    """That index's radix (MAQL; else 0)."""
    n_joint: int
    """The agents in that index, its digits (MAQL; else 0)."""
    sparse: int
    """Whether its rows are sparse (MAQL)."""
    n_table: int
    """Values per row: its actions, or MAQL's joint actions."""
    quirks: int
    """The departures from the paper the domain asks for, as bits (``QUIRK_BITS``)."""
    target: int
    """The domain's targeted action (-1: none), which maql-actions-by-object labels."""
    agents: int
    """The column of the first agent's object (maql-actions-by-object)."""
    target_lo: int
    """The targeted class's first column (maql-actions-by-object)."""
    target_hi: int
    """Its past-last column."""
    gamma: float
    alpha: float
    epsilon: float


_column, _flags = array("u4", readonly=True), array("u1", readonly=True)
ENTRIES = Group(tuple(Entries(
    trials=_column, episode=_column, step=_column, evaluation=_flags, reward=array("f8", readonly=True),
    done=_flags, objects=array("u2", 2, readonly=True),
)))  # fmt: skip
"""A tick's entries as one argument of the kernels: straight from a message's buffers."""
SETTINGS = Group(tuple(Settings(*[INT] * 12, FLOAT, FLOAT, FLOAT)))
_MINE, _JOINT = array("i8", readonly=True), array("u1", 2, readonly=True)
_TRACK, _RELEASED, _LIMITS, _VIEWS = array("i8", 2), array("b1"), array("i8"), array("i8")
_LAYOUT, _SIGHT, _ACTS_ON, _AVAILABLE = array("i8", 3), array("i4", 4), array("u1", 2), array("u1", 3)
_GENERATORS = (array("u4", 2), array("i8"))  # mt19937.streams
_ANSWERS = (array("u1"), array("u4"))  # the actions and table sizes a tick answers with
_PAYLOAD = array("u1", readonly=True)
_SCHEMA = (array("u1"), array("i8"), array("i8", 2), array("i8", 2))  # StateSchema's
_ANSWER_SCHEMA = (array("u1"), array("i8"))  # AnswerSchema's
STALE = -2
"""What :func:`observe_message` returns for a message whose tick is not after the last one."""


def objects(codec: StateCodec, arrays: Mapping[str, np.ndarray]) -> np.ndarray:
    """The (n, objects) :data:`CODE` array the kernels take, from each class's (n, count)
    codes as a state message carries them."""
    return np.concatenate([arrays[name] for name in codec.counts], axis=1, dtype=CODE)


class TrialAgent:
    """Agent ``agent_id``'s learners of ``algorithm`` (by default the run's first) in
    every trial of ``config``, whatever learns: which trials are its, where each one
    stands, and the check of a tick's entries against that."""

    def __init__(self, config: RunConfig, agent_id: str, algorithm: str | None = None) -> None:
        algorithm = algorithm or config.algorithms[0]
        domain = config.domain_model
        self.role = role = roles(algorithm, domain)[config.agent_ids.index(agent_id)]
        self.codec = codec = domain.codec()
        self.agent_id, self.algorithm, self.seed = agent_id, algorithm, config.seed
        self.first_trial = config.first_trial
        # on the wire the a-th algorithm's trial i is first_trial + a * trials + i
        self.first = config.first_trial + config.algorithms.index(algorithm) * config.trials
        self.slots = config.trials
        self.observes_joint = role.observes_joint
        counts = [codec.counts[c.name] for c in domain.classes]
        self.track = np.zeros((self.slots, 6), np.int64)
        self.released = np.zeros(self.slots, np.bool_)
        ends = np.cumsum(counts)
        multiset = TIES_BY_ID if domain.partial and domain.ties_by_id else MULTISET
        in_order = SEEN_FIRST if "own-class-unseen-last" in domain.quirks else IN_ORDER
        viewers = [next(a for a in domain.agents if domain.column(a) == view) for view in role.views]
        self.views = np.array(role.views, np.int64)
        self.layout = np.array(
            [
                [
                    (
                        end - n,
                        end,
                        multiset if c.name in role.abstracted else in_order if c.name == me.cls else IN_ORDER,
                    )
                    for c, n, end in zip(domain.classes, counts, ends)
                ]
                for me in viewers
            ],
            np.int64,
        ).reshape(len(viewers), -1, 3)
        tables = [domain.sight_table(me, codec) for me in viewers]
        self.sight = np.zeros((len(tables), *np.max([t.shape for t in tables], axis=0)), np.int32)
        for v, table in enumerate(tables):
            self.sight[v, : table.shape[0], : table.shape[1], : table.shape[2]] = table
        self.limits = np.repeat([len(codec.values[c.name]) for c in domain.classes], counts).astype(np.int64)
        self.class_of_column = np.repeat([c.name for c in domain.classes], counts).tolist()
        self.ticks = 0
        self.allocate(config)
        for slot in range(self.slots):
            self.start(slot)

    def allocate(self, config: RunConfig) -> None:
        """Set up what learns, for every trial slot, before the slots start."""

    @property
    def capacity(self) -> int:
        """Rows its tables hold room for (0 if it keeps none of its own)."""
        return 0

    def start(self, slot: int) -> None:
        """A fresh trial in ``slot``."""
        self.track[slot] = (-1, -1, EMPTY, 0, 0, 0)
        self.released[slot] = False

    def release(self, slot: int) -> None:
        """Forget a finished trial; its entries are refused from now on."""
        self.released[slot] = True

    def check(self, entries: Entries, mine: np.ndarray) -> str:
        """Why the entries at positions ``mine`` cannot be learned from this tick ("" if
        they can): one that is not the next one of a known trial of this agent. Changes
        nothing but what makes a second entry of a trial in the tick a duplicate."""
        self.ticks += 1
        known = (self.first, self.ticks, self.released, self.track, self.limits)
        fault = check_entries(tuple(entries), mine, *known)  # a tuple: see LearningAgent.values
        return self.fault(fault, entries)

    def fault(self, fault: int, entries: Entries) -> str:
        """What a kernel's fault code says, naming the class of a bad object."""
        if fault % N_FAULTS != BAD_OBJECTS:
            return FAULTS[fault % N_FAULTS]
        row = entries.objects[fault // N_FAULTS - 1]
        column = int(np.flatnonzero(row >= self.limits)[0])
        return f"bad {self.class_of_column[column]} objects"

    def learn(
        self,
        entries: Entries,
        mine: np.ndarray,
        joint: np.ndarray | None,
        actions: np.ndarray,
        sizes: np.ndarray,
    ) -> None:
        """After :meth:`check` passed them: learn from the last transition of each
        entry at ``mine`` and write its action (``NO_ACTION`` once the episode is over)
        and its trial's table size at the same positions of ``actions`` and ``sizes``.
        ``joint`` is the (len(mine), agents) u_{k-1} of a learner that observes it."""
        raise NotImplementedError

    def observe(
        self,
        entries: Entries,
        mine: np.ndarray,
        joint: np.ndarray | None,
        actions: np.ndarray,
        sizes: np.ndarray,
    ) -> str:
        """:meth:`check`, then :meth:`learn` if it passed.

        Returns:
            "", or the fault, with nothing changed, when an entry is not the next one of
            a known trial.
        """
        fault = self.check(entries, mine)
        if not fault:
            self.learn(entries, mine, joint, actions, sizes)
        return fault

    def key(self, objects: Mapping[str, Sequence[int]]) -> tuple[int, ...]:
        """κ(s, z) of one state in codes, as the codes its rows are stored under."""
        row = np.array([[code for name in self.codec.counts for code in objects[name]]], CODE)
        return self._kappa(row, 0)

    def _kappa(self, objects: np.ndarray, i: int) -> tuple[int, ...]:
        """κ(s, z) of entry ``i`` of a tick's ``objects``."""
        key = np.empty(objects.shape[1] * len(self.views), np.int32)
        kappa(objects, i, self.views, self.layout, self.sight, key)
        return tuple(key.tolist())


class LearningAgent(TrialAgent):
    """A built-in learner (DOO-Q or a baseline) in compiled kernels, following
    Algorithm 1 step by step. A MAQL learner learns from the joint action u_{k-1}
    instead of its own a_{k-1}."""

    def allocate(self, config: RunConfig) -> None:
        domain, role, joint = config.domain_model, self.role, self.observes_joint
        n_agents, radix = len(domain.agents), len(domain.agents[0].actions)  # MAQL: agents alike
        quirks = {q for q in domain.quirks if OWN_QUIRKS.get(q, self.algorithm) == self.algorithm}
        target, agents, target_lo, target_hi = -1, 0, 0, 0
        me = domain.agents[role.agents[0]]
        self.acts_on = np.zeros((0, 0), np.uint8)
        self.available = np.zeros((0, 0, 0), np.uint8)
        if quirks & {"maql-actions-by-object", "saql-updates-by-name"}:  # see learners.targeted, .listed
            action, cls = domain.targeted
            target, agents = me.actions.index(action), domain.column(domain.agents[0])
            target_lo, target_hi = domain.columns(cls).start, domain.columns(cls).stop
            self.acts_on = domain.target_table(me, self.codec)
        if "maql-actions-by-object" in quirks:
            radix += domain.counts[cls]
        if "saql-updates-by-name" in quirks:
            self.available = domain.available_table(self.codec)
        table_actions = radix**n_agents if joint else role.n_actions
        # MAQL's rows and a joint SAQL's are sparse: a state sees a handful of its joint actions
        sparse = joint or role.joint
        self.table = QTable(len(self.limits) * len(role.views), table_actions, self.slots, sparse=sparse)
        self.mt, self.pos = mt19937.streams(self.slots)
        self.settings = Settings(
            rule=RULE[self.algorithm],
            n_moves=role.n_actions,
            place=radix ** (n_agents - 1 - role.agents[0]) if joint else 1,
            radix=radix if joint else 0,
            n_joint=n_agents if joint else 0,
            sparse=int(sparse),
            n_table=table_actions,
            quirks=sum(QUIRK_BITS.get(q, 0) for q in quirks),
            target=target,
            agents=agents,
            target_lo=target_lo,
            target_hi=target_hi,
            gamma=float(config.gamma),
            alpha=float(config.alpha),
            epsilon=float(config.epsilon),
        )
        # what the kernels take: tuples, which numba takes apart in half a NamedTuple's time
        self.values = tuple(self.settings)

    @property
    def capacity(self) -> int:
        return self.table.capacity

    def start(self, slot: int) -> None:
        """A fresh trial in ``slot``: empty table, generator (seed, trial, agent)."""
        super().start(slot)
        self.table.drop(slot)
        trial = self.first_trial + slot
        mt19937.load(self.mt, self.pos, slot, generator(self.seed, trial, self.agent_id).getstate())

    def release(self, slot: int) -> None:
        super().release(slot)
        self.table.drop(slot)

    def learn(
        self,
        entries: Entries,
        mine: np.ndarray,
        joint: np.ndarray | None,
        actions: np.ndarray,
        sizes: np.ndarray,
    ) -> None:
        self.table.reserve(len(mine))
        learn_entries(
            tuple(entries), mine, NO_JOINT if joint is None else joint, self.first, self.track, self.mt,
            self.pos, self.table.arrays(), self.values, self.views, self.layout, self.sight, self.acts_on,
            self.available, actions, sizes,
        )  # fmt: skip

    def observe(
        self,
        entries: Entries,
        mine: np.ndarray,
        joint: np.ndarray | None,
        actions: np.ndarray,
        sizes: np.ndarray,
    ) -> str:
        """:meth:`check`, then :meth:`learn` if it passed, in one compiled call: a node
        with no other learner to check first saves a call per tick."""
        self.table.reserve(len(mine))
        self.ticks += 1
        fault = observe_entries(
            tuple(entries), mine, NO_JOINT if joint is None else joint, self.first, self.ticks, self.released,
            self.track, self.mt, self.pos, self.table.arrays(), self.limits, self.values, self.views,
            self.layout, self.sight, self.acts_on, self.available, actions, sizes,
        )  # fmt: skip
        return self.fault(fault, entries)

    def message_tick(
        self, schema: StateSchema, answer: AnswerSchema, out: np.ndarray, actions: np.ndarray,
        sizes: np.ndarray, reply: np.ndarray,
    ) -> Callable[[bytes, int], int]:  # fmt: skip
        """A call ``tick(payload, last_tick)`` that does :meth:`observe` of the entries of
        state message ``payload``, one per trial of this agent, read in the same compiled
        call, which also writes the answer's message into ``reply``
        (:mod:`moomdp.core.step_messages`); ``out`` gets the message's tick and the
        answer's length. Everything but the message and the last tick answered is bound
        to the compiled call, and checked, once (again when the Q-table's index is
        replaced): on an agent's hot path those checks cost more than the kernel's work.

        ``tick`` returns UNREAD, with nothing changed, for a message to read in Python
        (also one of another number of entries than ``len(actions)``); STALE, with
        nothing changed but ``out``, for one whose tick is not after ``last_tick``; else
        0 or the fault code of :func:`check_entries` (:meth:`fault` says what it is).
        """
        table, n = self.table, len(actions)
        arrays: tuple[np.ndarray, ...] = ()  # the table's, as the call is bound to them
        call: Callable[..., int] = observe_message

        def tick(payload: bytes, last_tick: int) -> int:
            nonlocal arrays, call
            table.reserve(n)
            if (current := table.arrays()) is not arrays:
                arrays = current
                call = bind(
                    observe_message, schema.names, schema.ends, schema.form, schema.classes, answer.pieces,
                    answer.piece_ends, out, self.first, self.released, self.track, self.mt, self.pos, arrays,
                    self.limits, self.values, self.views, self.layout, self.sight, self.acts_on,
                    self.available, actions, sizes, reply,
                )  # fmt: skip
            self.ticks += 1
            # the free arguments, of the kernel's types by construction: bind checks them never
            return call(np.frombuffer(payload, np.uint8), int(last_tick), self.ticks)

        return tick

    def value(self, slot: int, key: tuple[int, ...], action: int) -> float:
        """Q(s, a) in one trial (0 if never updated), for inspection."""
        row = self.table.lookup(slot, key)
        return 0.0 if row == EMPTY else max(0.0, self.table.row_values(row)[action])

    def snapshot(self, slot: int) -> dict[str, Any]:
        """Between episodes: one trial's table, generator and last episode."""
        return {
            "table": self.table.export(slot),
            "rng": mt19937.state_of(self.mt, self.pos, slot),
            "episode": int(self.track[slot, EPISODE]),
        }

    def restore(self, slot: int, snap: dict[str, Any]) -> None:
        """Inverse of :meth:`snapshot`."""
        self.start(slot)
        self.table.load(slot, snap["table"])
        mt19937.load(self.mt, self.pos, slot, snap["rng"])
        self.track[slot, EPISODE] = snap["episode"]


class HostedAgent(TrialAgent):
    """A learner of your own (:mod:`moomdp.learners.learner`), ``cls``, that ``algorithm``
    names: one instance per trial, driven entry by entry in Python."""

    def __init__(self, config: RunConfig, agent_id: str, algorithm: str, cls: type[Learner]) -> None:
        self.cls = cls
        super().__init__(config, agent_id, algorithm)

    def allocate(self, config: RunConfig) -> None:
        self.gamma, self.epsilon, self.domain = config.gamma, config.epsilon, config.domain_model
        self.learners: list[Learner | None] = [None] * self.slots

    def start(self, slot: int) -> None:
        """A fresh trial in ``slot``: a new learner, generator (seed, trial, agent)."""
        super().start(slot)
        trial = self.first_trial + slot
        rng = numpy_generator(self.seed, trial, self.agent_id)
        n_actions = self.role.n_actions
        setting = Setting(self.agent_id, trial, n_actions, self.gamma, self.epsilon, self.domain, rng)
        self.learners[slot] = self._call(trial, "__init__", self.cls, setting)

    def release(self, slot: int) -> None:
        super().release(slot)
        self.learners[slot] = None

    def learn(
        self,
        entries: Entries,
        mine: np.ndarray,
        joint: np.ndarray | None,
        actions: np.ndarray,
        sizes: np.ndarray,
    ) -> None:
        """Each entry at ``mine`` to its trial's learner, in Python.

        Raises:
            LearnerError: a learner raised, or returned what is not one of its actions.
        """
        n_actions = self.role.n_actions
        for i in mine.tolist():
            slot = int(entries.trials[i]) - self.first
            learner = self.learners[slot]
            obs = Observation(
                int(entries.episode[i]), int(entries.step[i]), bool(entries.evaluation[i]),
                float(entries.reward[i]), int(entries.done[i]),
                self._kappa(entries.objects, i), tuple(entries.objects[i].tolist()),
            )  # fmt: skip
            self.track[slot, EPISODE], self.track[slot, STEP] = obs.episode, obs.step
            trial = self.first_trial + slot
            action = self._call(trial, "observe", learner.observe, obs)
            size = self._call(trial, "size", learner.size)
            if obs.done == RUNNING and not (_integer(action) and 0 <= action < n_actions):
                raise LearnerError(
                    f"learner {self.algorithm} returned {action!r} in trial {trial} (episode "
                    f"{obs.episode}, step {obs.step}); {self.agent_id}'s actions are 0 to {n_actions - 1}"
                )
            if not (_integer(size) and 0 <= size < 2**32):
                raise LearnerError(f"learner {self.algorithm}: size() returned {size!r}, not a count")
            actions[i] = action if obs.done == RUNNING else NO_ACTION
            sizes[i] = size

    def _call(self, trial: int, what: str, fn: Any, *args: Any) -> Any:
        """``fn(*args)``, a learner's own code; what it raises, as a LearnerError that
        says where (the original is its cause)."""
        try:
            return fn(*args)
        except Exception as exc:
            message = f"learner {self.algorithm} raised in {what} in trial {trial}: {exc!r}"
            raise LearnerError(message) from exc

    def snapshot(self, slot: int) -> dict[str, Any]:
        """Between episodes: one trial's learner, generator and last episode."""
        learner = self.learners[slot]
        return {
            "learner": self._call(self.first_trial + slot, "state", learner.state),
            "rng": learner.setting.rng.bit_generator.state,
            "episode": int(self.track[slot, EPISODE]),
        }

    def restore(self, slot: int, snap: dict[str, Any]) -> None:
        """Inverse of :meth:`snapshot`."""
        self.start(slot)
        learner = self.learners[slot]
        self._call(self.first_trial + slot, "load", learner.load, snap["learner"])
        learner.setting.rng.bit_generator.state = snap["rng"]
        self.track[slot, EPISODE] = snap["episode"]


def _integer(value: Any) -> bool:
    return isinstance(value, int | np.integer) and not isinstance(value, bool)


# The kernels index 2-D arrays element by element and never take a row view such as
# objects[i]: each view costs two atomic reference count updates, which were a quarter
# of an agent's time.


@kernel(inline=True)
def kappa(
    objects: np.ndarray, i: int, views: np.ndarray, layout: np.ndarray, sight: np.ndarray, key: np.ndarray
) -> int:
    """κ(s, z) of entry ``i`` into ``key``, from each viewpoint v in turn (one, but for
    SAQL on a partially observable domain): the object at column ``views[v]``, then
    every class's objects in order without it; a class ``layout[v]`` marks abstracted
    is a multiset (sorted codes). With a ``sight`` table (a partially observable
    domain's, see ``Domain.sight_table``) the viewpoint's own object reads 0 and each
    other object what it sees of it, a multiset sorted by rank.
    Returns how many other objects are seen (all of them, fully observable)."""
    partial = sight.shape[1] > 0
    width = objects.shape[1]
    seen = 0
    for v in range(len(views)):
        view = views[v]
        own = objects[i, view]
        key[v * width] = 0 if partial else own
        j = v * width + 1
        for c in range(layout.shape[1]):
            lo = j
            for o in range(layout[v, c, START], layout[v, c, END]):
                if o != view:
                    key[j] = sight[v, c, own, objects[i, o]] if partial else objects[i, o]
                    j += 1
            if layout[v, c, ABSTRACT] != IN_ORDER:
                _sort(key, lo, j, layout[v, c, ABSTRACT])
            if partial:
                for k in range(lo, j):
                    if key[k] >> RANK_SHIFT != UNSEEN_RANK:
                        seen += 1
                    key[k] &= SIGHT_SEEN
            else:
                seen += j - lo
    return seen


@kernel(inline=True)
def _sort(key: np.ndarray, lo: int, hi: int, order: int) -> None:
    """Sort ``key[lo:hi]`` in place by :func:`_rank` (insertion sort: a handful of
    codes; stable, so equal ones keep their order)."""
    for a in range(lo + 1, hi):
        code = key[a]
        rank = _rank(code, order)
        b = a - 1
        while b >= lo and _rank(key[b], order) > rank:
            key[b + 1] = key[b]
            b -= 1
        key[b + 1] = code


@kernel(inline=True)
def _rank(code: int, order: int) -> int:
    """What a layout ``order`` sorts a class's codes by: the code (MULTISET), its sight's
    rank (TIES_BY_ID), or whether it is unseen (SEEN_FIRST)."""
    if order == MULTISET:
        return code
    if order == TIES_BY_ID:
        return code >> RANK_SHIFT
    return 1 if code >> RANK_SHIFT == UNSEEN_RANK else 0  # SEEN_FIRST


@kernel(export=(INT, (ENTRIES, _MINE, INT, INT, _RELEASED, _TRACK, _LIMITS)))
def check_entries(entries, mine, first, tick, released, track, limits):  # fmt: skip
    """See :meth:`LearningAgent.check`. Returns 0, or the first bad entry as
    ``(i + 1) * len(FAULTS) + fault``."""
    trials, episode, step, evaluation, reward, done, objects = entries
    n_faults = N_FAULTS
    slots = len(track)
    for j in range(len(mine)):
        i = mine[j]
        s = np.int64(trials[i]) - first
        if s < 0 or s >= slots or released[s]:
            return (i + 1) * n_faults + 1
        if track[s, SEEN] == tick:
            return (i + 1) * n_faults + 2
        track[s, SEEN] = tick
        if evaluation[i] > 1 or done[i] > 2 or not (reward[i] >= 0.0 and reward[i] < np.inf):
            return (i + 1) * n_faults + 3
        if step[i] == 0:
            in_sequence = episode[i] > track[s, EPISODE]
        else:
            in_sequence = episode[i] == track[s, EPISODE] and step[i] == track[s, STEP] + 1
        if not in_sequence:
            return (i + 1) * n_faults + 4
        for o in range(objects.shape[1]):
            if objects[i, o] >= limits[o]:
                return (i + 1) * n_faults + BAD_OBJECTS
    return 0


@kernel(export=(INT, (
    ENTRIES, _MINE, _JOINT, INT, INT, _RELEASED, _TRACK, *_GENERATORS, TABLE, _LIMITS, SETTINGS, _VIEWS,
    _LAYOUT, _SIGHT, _ACTS_ON, _AVAILABLE, *_ANSWERS,
)))  # fmt: skip
def observe_entries(
    entries, mine, joint, first, tick, released, track, mt, pos, table, limits, settings, views, layout,
    sight, acts_on, available, actions, sizes,
):  # fmt: skip
    """:func:`check_entries`, then :func:`learn_entries` if it passed; see
    :meth:`LearningAgent.observe`."""
    fault = check_entries(entries, mine, first, tick, released, track, limits)
    if fault == 0:
        learn_entries(
            entries, mine, joint, first, track, mt, pos, table, settings, views, layout, sight, acts_on,
            available, actions, sizes,
        )  # fmt: skip
    return fault


@kernel(export=(INT, (
    _PAYLOAD, INT, INT, *_SCHEMA, *_ANSWER_SCHEMA, array("i8"), INT, _RELEASED, _TRACK, *_GENERATORS, TABLE,
    _LIMITS, SETTINGS, _VIEWS, _LAYOUT, _SIGHT, _ACTS_ON, _AVAILABLE, *_ANSWERS, array("u1"),
)))  # fmt: skip
def observe_message(
    payload, last_tick, ticks, names, ends, form, classes, answer_pieces, answer_ends, out, first, released,
    track, mt, pos, table, limits, settings, views, layout, sight, acts_on, available, actions, sizes, reply,
):  # fmt: skip
    """See :meth:`LearningAgent.message_tick`: every entry of the message is the agent's.
    The arguments that change from message to message come first, for
    :func:`~moomdp.core.compiled.bind`."""
    spans = np.empty((len(ends), 2), np.int64)
    n = read(payload, names, ends, form, classes, spans)
    if n == UNREAD or n != len(actions):
        return UNREAD
    out[0] = spans[TICK, 0]
    if out[0] <= last_tick:
        return STALE
    fault = observe_entries(
        entries(payload, spans, classes, n), np.arange(n), np.zeros((0, 0), np.uint8), first, ticks, released,
        track, mt, pos, table, limits, settings, views, layout, sight, acts_on, available, actions, sizes,
    )  # fmt: skip
    if fault == 0:
        out[1] = write_answer(answer_pieces, answer_ends, out[0], actions, sizes, reply)
    return fault


@kernel(export=(VOID, (
    ENTRIES, _MINE, _JOINT, INT, _TRACK, *_GENERATORS, TABLE, SETTINGS, _VIEWS, _LAYOUT, _SIGHT, _ACTS_ON,
    _AVAILABLE, *_ANSWERS,
)))  # fmt: skip
def learn_entries(
    entries, mine, joint, first, track, mt, pos, table, settings, views, layout, sight, acts_on, available,
    actions, sizes,
):  # fmt: skip
    """See :meth:`LearningAgent.learn`; ``joint[j]`` belongs to entry ``mine[j]``."""
    trials, episode, step, evaluation, reward, done, objects = entries
    keys, owner, q, best, policy, index, counts, free, filled, head, links, values, free_entries = table
    (
        rule, n_moves, place, radix, n_joint, sparse, n_table, quirks, target, agents, target_lo, target_hi,
        gamma, alpha, epsilon,
    ) = settings  # fmt: skip
    by_object = quirks & BY_OBJECT != 0
    by_name = quirks & BY_NAME != 0
    learns_in_evaluations = quirks & IN_EVALUATIONS != 0
    # see moomdp.learners.targeted and .listed
    where = (target, n_moves // len(available) if by_name else n_moves, radix, agents, target_lo, target_hi)
    first_visit = quirks & FIRST_VISIT != 0
    on_prior_tie = quirks & CACHE_ON_PRIOR_TIE != 0
    # MAQL's other agents: keyed by the joint action's components from their own on, acting at random
    keyed_from = place * radix if quirks & FIRST_AGENT_LEARNS else n_table
    at_random = radix != 0 and keyed_from < n_table
    key = np.empty(keys.shape[1], np.int32)
    for j in range(len(mine)):
        i = mine[j]
        s = np.int64(trials[i]) - first
        seen = kappa(objects, i, views, layout, sight, key)
        explore = evaluation[i] == 0
        learning = explore or learns_in_evaluations
        if step[i] == 0:
            track[s, PREV_ROW] = EMPTY
        track[s, EPISODE] = episode[i]
        track[s, STEP] = step[i]
        prev = track[s, PREV_ROW]
        # the row of the state, which the agent acts in while the episode runs, is the
        # s' of the update too: one probe of the index instead of two. A row just added
        # bootstraps as 0, like a state never seen.
        row = EMPTY
        if done[i] == RUNNING and rule != RANDOM:
            row = (
                add(index, keys, owner, counts, free, s, key)
                if learning
                else find(index, keys, owner, s, key)
            )
        if prev != EMPTY and learning:
            action = track[s, PREV_ACTION]
            if by_object:
                action = targeted.label_joint(joint, j, track[s, PREV_LABELS], n_table, where)
            elif radix:
                action = 0
                for o in range(joint.shape[1]):
                    action = action * radix + joint[j, o]
                action %= keyed_from
            following = row
            if done[i] == TRUNCATED:
                following = find(index, keys, owner, s, key)
            # first-visit-reward: a new entry takes the reward, bootstrapping nothing
            fresh = first_visit and (
                qlearning.sparse_value(head, links, values, prev, action) < 0
                if sparse
                else q[prev, action] < 0
            )
            value = reward[i]
            if rule == OPTIMISTIC:
                if following != EMPTY and not fresh:
                    value += gamma * best[following]
                if on_prior_tie:
                    filled[s] += dooq.update_on_prior_tie(q, best, policy, prev, action, value, first_visit)
                else:
                    filled[s] += dooq.update(q, best, policy, prev, action, value)
            elif sparse:
                if done[i] != TERMINAL and not fresh:
                    if by_object:
                        value += gamma * targeted.fit_max(
                            head, links, values, following, objects, i, n_joint, acts_on, where
                        )
                    else:
                        value += gamma * qlearning.sparse_max_value(head, links, values, following)
                filled[s] += qlearning.sparse_update(
                    head, links, values, counts, free_entries, prev, action, value, 1.0 if fresh else alpha
                )
            else:
                if done[i] != TERMINAL and not fresh:
                    value += gamma * qlearning.max_value(q, following)
                filled[s] += qlearning.update(q, prev, action, value, 1.0 if fresh else alpha)
        track[s, PREV_ROW] = EMPTY
        if done[i] != RUNNING:
            actions[i] = NO_ACTION
        else:
            if rule == RANDOM or at_random or (quirks & BLIND_RANDOM and rule == OPTIMISTIC and seen == 0):
                action = mt19937.below(mt, pos, s, n_moves)
            elif rule == OPTIMISTIC and on_prior_tie:
                action = dooq.act_on_cache(q, policy, row, explore, epsilon, n_moves, mt, pos, s)
            elif rule == OPTIMISTIC:
                action = dooq.act(policy, row, explore, epsilon, n_moves, mt, pos, s)
            elif by_name:
                action = listed.act(
                    q, row, objects, i, available, acts_on, where, explore, epsilon, n_moves, mt, pos, s
                )
            elif by_object:
                action = targeted.act(
                    head, links, values, row, objects, i, n_joint, acts_on, where, explore, epsilon, place,
                    mt, pos, s,
                )  # fmt: skip
            elif sparse:
                action = qlearning.sparse_act(
                    head, links, values, n_table, row, explore, epsilon, n_moves, place, mt, pos, s
                )
            else:
                action = qlearning.act(q, row, explore, epsilon, n_moves, place, mt, pos, s)
            actions[i] = action
            if learning:
                track[s, PREV_ROW] = row
                track[s, PREV_ACTION] = action
                if by_name:  # the entry its update goes to
                    named = listed.named(objects, i, action, available, acts_on, where, n_moves)
                    track[s, PREV_ACTION] = named
                if by_object:
                    track[s, PREV_LABELS] = targeted.labels(objects, i, n_joint, acts_on, where)
        sizes[i] = filled[s]
