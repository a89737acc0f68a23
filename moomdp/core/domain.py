"""The domain interface: what a cooperative task must say for the runtime to run it.

A domain is a MOO-MDP. The runtime never looks inside it beyond this contract, so
every domain runs on the same env server, agent nodes, orchestrator, loopback mode,
checkpoints and learners.

The contract
    ``classes``
        The dynamic object classes (:class:`~moomdp.core.formalism.ObjectClass`), in the
        order a state message carries them and κ lists them. Static objects (walls)
        are the domain's own business and never travel.
    ``counts``
        How many objects of each class; fixed for the run.
    ``agents``
        The agents in agent order, each an :class:`Agent`: its id (the agent node's
        name), the object it is (class and id within the class) and its own action
        names. Agents may differ: two agent classes with different actions are fine.
    ``abstracted``
        DOO-Q's abstraction set z: the classes whose objects lose their identities in
        κ(s, z) (sorted into a multiset). The agent's own object always keeps its place.
    ``base_state(rng)``
        A trial's base state, drawn from ``rng`` (the trial's own generator).
    ``episode_start(base, rng)``
        A fresh state for the next episode, from the base state and ``rng``. It must
        not alias ``base``'s object lists.
    ``step(state, joint, rng)``
        Apply the joint action in place and return the reward every agent receives:
        ``joint[i]`` is agent i's action index, or None when it does not act this step
        (a single-agent learner moves one agent at a time). The agents' rules apply in
        agent order; nature's moves (objects no agent controls, such as a prey) and
        rules with probability below 1 draw from ``rng``, the trial's generator, and
        from nothing else, so a trial is determined by its seed.
        Rewards are finite and never negative: DOO-Q's optimistic update starts every
        value at 0 and only raises it.
    ``terminal(state)``
        Whether the episode ends in ``state``.
    ``render(state)``
        The state as text rows, for ``moomdp watch``.
    ``partial`` and ``sight(agent, own, cls, other)`` (optional)
        Partial observability. With ``partial`` set, an agent does not see its own
        object's values nor the other objects as they are, but each other object as
        ``sight`` returns it from its own object's values ``own``: (what it sees, an
        int in [0, 2**15), one value for every object it cannot see; the object's
        rank, an int in [0, 2**15), :data:`UNSEEN_RANK` for an object it cannot see). κ's
        multisets then list their objects by rank (nearest first, say), those of
        equal rank by what is seen, or in id order with ``ties_by_id``. A class
        outside z lists what is seen in id order.
    ``targeted`` and ``acts_on(agent, own, other)`` (optional)
        An action that acts on one object of a class, as (action name, class name): on
        the lowest-id object ``acts_on`` says the agent's object, with values ``own``,
        acts on (Goldmine's get_gold and the pieces on the miner's cell). Only a quirk
        that keys actions by their object reads it.
    ``available(agent, action, own)`` (optional)
        Whether ``agent`` may take ``action`` while its object has the values ``own``,
        as an OO-MDP action's precondition says (Goldmine: not a move into a wall); every
        action by default. Only a quirk that lists the applicable actions reads it.
    ``resumes_after_evaluation`` (optional)
        Whether a learning episode that follows an evaluation episode starts in the
        state that episode stopped in, rather than a fresh start (as an old code's
        environment did, never reset after an evaluation): where the step cap cut it,
        or in the terminal state, so that the learning episode ends at once, 0 steps.
    ``joint_central`` (optional)
        Whether SAQL, the one central learner, moves every agent each step over their
        joint actions, rather than one agent a step over (agent, action) pairs.
    ``reference`` (optional)
        Published results to measure the domain's experiments against
        (:class:`Reference`): ``moomdp experiment`` and ``moomdp plot --reference``
        draw them beside a run's.
    ``quirks`` (optional)
        Departures of the learners from the paper's rules, by name
        (:data:`moomdp.core.algorithms.QUIRKS`), for a preset that runs a domain as a
        published code did.
    ``coded(codec)`` (optional)
        A compiled transition over coded states (:class:`CodedDynamics`), the fast path
        of the env server, and what the fused engine needs. None (the default) runs
        ``step`` on decoded states: slower, but the same results, which
        :func:`moomdp.testing.check_domain` verifies for a domain that has both.
        Import the compiled module inside ``coded``: agent nodes import the domain but
        choose how their own kernels compile before any kernel is defined.

States are plain data, :data:`~moomdp.core.formalism.State`: class name -> objects in id
order -> attribute values, one list per object, in the class's attribute order.

A domain class also declares ``name`` (its registry name), ``Params`` (a frozen
dataclass of its parameters, each field with a default and a one-line docstring,
raising ValueError in ``__post_init__`` for values it cannot run) and, if it cannot
host every learner, ``algorithms``. It is built as ``cls(params, gamma)``, where
``gamma`` is the run's discount factor (a reward may use it, as Goldmine's does).
"""

from __future__ import annotations

import random
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol

import numpy as np

from moomdp.core.codec import StateCodec
from moomdp.core.formalism import ObjectClass, State

DOES_NOT_ACT = -1
"""An agent's entry in a coded joint action when it does not act this step."""
RANK_SHIFT, SIGHT_SEEN = 16, 0xFFFF
"""A sight table's entry is ``rank << RANK_SHIFT | seen``; ``SIGHT_SEEN`` masks what is seen."""
UNSEEN_RANK = 2**15 - 1
"""The rank ``Domain.sight`` gives an object the agent cannot see: after every other."""


@dataclass(frozen=True)
class Reference:
    """Published results of a domain: a CSV shipped in a package, one row per algorithm
    (lower-cased, it names the algorithm) and evaluation ``episode``, with ``trials`` and
    ``<column>_mean`` and ``<column>_ci95`` (the 95% CI's half-width) for the metrics
    it has: ``disc_reward`` (discounted return), ``steps``, ``qtable`` (entries)."""

    package: str
    """The package the CSV ships in (``importlib.resources``)."""
    resource: str
    """Its file name there."""
    label: str
    """What figures call it."""
    checkpoints: tuple[int, ...]
    """The episodes an experiment's summary sets beside it."""
    renamed: tuple[tuple[str, str], ...] = ()
    """(its name, the algorithm's here) for each algorithm it calls otherwise."""


@dataclass(frozen=True)
class Agent:
    """One agent: its node's id, the object it is, and its own actions."""

    id: str
    cls: str
    """The class of its object."""
    index: int
    """Its object's id among the objects of its class."""
    actions: tuple[str, ...]
    """Its individual actions; action i is ``actions[i]``."""


class CodedDynamics(Protocol):
    """A domain's compiled transition over coded states: the env server's fast path.

    ``kernel`` is a compiled function (``@moomdp.core.compiled.kernel``)::

        kernel(slots, joint, done, objects, rewards, terminal, mt, pos, tables)

    For each entry i whose slot ``slots[i]`` has ``done`` RUNNING: apply ``joint[i]``
    (agent a's action, or -1 when it does not act) to the slot's row of ``objects``
    (every class's (slots, count) codes, a tuple in the domain's class order) in place,
    and write the reward to ``rewards[i]`` and whether the new state is terminal to
    ``terminal[i]``. ``tables`` is the dynamics' own tuple of arrays and numbers,
    passed as it is. Being compiled, the kernel is also what the fused engine calls
    from the compiled loop of a whole episode.

    One that draws (nature's moves, rules with probability below 1) sets ``draws`` and
    takes the trials' generators as :mod:`moomdp.core.mt19937` streams, ``mt`` and
    ``pos``, stream s being slot s's: it must draw what ``step`` draws from a
    ``random.Random``, in the same order, so both paths give the same trials.
    """

    draws: bool
    kernel: Callable[..., None]
    tables: tuple


class Domain(ABC):
    """A cooperative MOO-MDP that the runtime can run; see the module docstring."""

    name: ClassVar[str]
    Params: ClassVar[type]
    algorithms: ClassVar[tuple[str, ...] | None] = None
    """The learners it supports (None: every one whose needs it meets)."""

    classes: tuple[ObjectClass, ...]
    counts: Mapping[str, int]
    agents: tuple[Agent, ...]
    abstracted: frozenset[str]
    partial: ClassVar[bool] = False
    """Whether agents see the other objects through :meth:`sight` only."""
    ties_by_id: bool = False
    """With ``partial``: whether κ's multisets keep objects of equal rank in id order."""
    targeted: ClassVar[tuple[str, str] | None] = None
    """(action name, class name) of an action that acts on one object of that class."""
    resumes_after_evaluation: bool = False
    """Whether a learning episode after an evaluation episode starts where it stopped."""
    joint_central: ClassVar[bool] = False
    """Whether SAQL moves every agent each step (a joint action) instead of one."""
    reference: ClassVar[Reference | None] = None
    """The published results its experiments are measured against, if any."""
    quirks: frozenset[str] = frozenset()
    """The learners' departures from the paper that the domain asks for (see ``QUIRKS``)."""

    def __init__(self, params: Any, gamma: float) -> None:
        self.params, self.gamma = params, gamma

    @abstractmethod
    def base_state(self, rng: random.Random) -> State: ...

    @abstractmethod
    def episode_start(self, base: State, rng: random.Random) -> State: ...

    @abstractmethod
    def step(self, state: State, joint: Sequence[int | None], rng: random.Random) -> float: ...

    @abstractmethod
    def terminal(self, state: State) -> bool: ...

    def render(self, state: State) -> list[str]:
        """Text rows for ``moomdp watch``; by default each class's objects."""
        return [f"{c.name}: {state[c.name]}" for c in self.classes]

    def sight(self, agent: Agent, own: Sequence[int], cls: str, other: Sequence[int]) -> tuple[int, int]:
        """With ``partial``: (what ``agent`` sees, the rank) of an object of class ``cls``
        with values ``other``, its own object having the values ``own``."""
        raise NotImplementedError(f"domain {self.name} sets partial but has no sight")

    def sight_table(self, agent: Agent, codec: StateCodec) -> np.ndarray:
        """:meth:`sight` over codes, for the agents' kernels: ``table[c, own, other]`` is
        ``rank << 16 | seen`` for an object of the c-th class with code ``other`` seen from
        ``agent``'s own object's code ``own``; an empty table for a domain that is not
        ``partial``.

        Raises:
            ValueError: a sight out of range.
        """
        if not self.partial:
            return np.zeros((0, 1, 1), np.int32)
        mine = codec.values[agent.cls]
        table = np.zeros((len(self.classes), len(mine), max(map(len, codec.values.values()))), np.int32)
        for c, cls in enumerate(self.classes):
            for a, own in enumerate(mine):
                for b, other in enumerate(codec.values[cls.name]):
                    seen, rank = self.sight(agent, own, cls.name, other)
                    if not (0 <= seen < 2**15 and 0 <= rank < 2**15):
                        raise ValueError(f"domain {self.name}: sight {seen, rank} is not in [0, 2**15)")
                    table[c, a, b] = rank << RANK_SHIFT | seen
        return table

    def acts_on(self, agent: Agent, own: Sequence[int], other: Sequence[int]) -> bool:
        """With ``targeted``: whether ``agent``'s targeted action, its own object having
        the values ``own``, may act on an object of the targeted class with ``other``."""
        raise NotImplementedError(f"domain {self.name} sets targeted but has no acts_on")

    def target_table(self, agent: Agent, codec: StateCodec) -> np.ndarray:
        """:meth:`acts_on` over codes, for the agents' kernels: ``table[own, other]`` is 1
        where ``agent``'s object with code ``own`` may act on the targeted class's object
        with code ``other``; an empty table for a domain without ``targeted``."""
        if self.targeted is None:
            return np.zeros((0, 0), np.uint8)
        mine, theirs = codec.values[agent.cls], codec.values[self.targeted[1]]
        return np.array([[self.acts_on(agent, own, other) for other in theirs] for own in mine], np.uint8)

    def available(self, agent: Agent, action: int, own: Sequence[int]) -> bool:
        """Whether ``agent`` may take ``action`` while its object has the values ``own``."""
        return True

    def available_table(self, codec: StateCodec) -> np.ndarray:
        """:meth:`available` over codes, for the agents' kernels: ``table[k, a, own]`` is 1
        where agent k may take its action a while its object has code ``own``."""
        width = max(len(codec.values[a.cls]) for a in self.agents)
        table = np.zeros((len(self.agents), max(len(a.actions) for a in self.agents), width), np.uint8)
        for k, agent in enumerate(self.agents):
            for action in range(len(agent.actions)):
                for code, own in enumerate(codec.values[agent.cls]):
                    table[k, action, code] = self.available(agent, action, own)
        return table

    def coded(self, codec: StateCodec) -> CodedDynamics | None:
        """The compiled transition, if the domain has one."""
        return None

    def codec(self) -> StateCodec:
        """The codes of the domain's objects, which is what a state message carries."""
        return StateCodec(self.classes, self.counts)

    def column(self, agent: Agent) -> int:
        """The position of ``agent``'s object among all the objects, class after class."""
        return self.columns(agent.cls)[agent.index]

    def columns(self, cls: str) -> range:
        """The positions of class ``cls``'s objects among all the objects, class after class."""
        offset = 0
        for c in self.classes:
            if c.name == cls:
                return range(offset, offset + self.counts[cls])
            offset += self.counts[c.name]
        raise ValueError(f"{cls} is not a class of domain {self.name}")
