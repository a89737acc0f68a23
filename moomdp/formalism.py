"""The MOO-MDP formalism <C, O, U, T, D, R> as a small typed API.

A domain is written as object classes with finite attributes, terms (boolean
functions of the state and the acting agent) and rules <action, condition, effect,
probability>. :meth:`MOOMDP.step_batch` applies a joint action the way the paper
does: the individual actions one after another in agent order, each firing the first
of its rules whose condition holds. :func:`abstract_state` is κ(s, z).

The engine works on a batch of states at once (one per trial in flight), so a step
costs a few array operations per rule whatever the number of trials: a
:data:`BatchState` maps each class to an int array ``(states, objects, attributes)``
(the object id is its position). :meth:`MOOMDP.step` is the same engine on one state
written as plain lists, for tests and examples.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from itertools import product

import numpy as np

State = dict[str, list[list[int]]]
"""One concrete state: class name -> objects in id order -> attribute values."""

BatchState = dict[str, np.ndarray]
"""Many concrete states: class name -> int array (states, objects, attributes)."""


@dataclass(frozen=True)
class Attribute:
    """An attribute with a finite domain of integer values."""

    name: str
    domain: tuple[int, ...]


@dataclass(frozen=True)
class ObjectClass:
    """A class of objects; ``static`` classes (walls) never change during a run."""

    name: str
    attributes: tuple[Attribute, ...]
    static: bool = False

    @cached_property
    def values(self) -> list[tuple[int, ...]]:
        """Every possible object state of this class, sorted; its position is its code."""
        return sorted(product(*(a.domain for a in self.attributes)))

    @cached_property
    def _code_table(self) -> tuple[np.ndarray, np.ndarray]:
        offsets = np.array([min(a.domain) for a in self.attributes])
        table = np.full([max(a.domain) - min(a.domain) + 1 for a in self.attributes], -1, dtype=np.int64)
        for code, v in enumerate(self.values):
            table[tuple(np.array(v) - offsets)] = code
        return table, offsets

    def code(self, objects: np.ndarray) -> np.ndarray:
        """The codes of an array of object states (attributes on the last axis)."""
        table, offsets = self._code_table
        shifted = objects - offsets
        return table[tuple(shifted[..., a] for a in range(len(self.attributes)))]


Term = Callable[[BatchState, int, np.ndarray], np.ndarray]
"""A boolean function of the state and the acting agent's index (touch_N, on...),
evaluated for the states ``rows`` of a batch: one bool per row."""

Effect = Callable[[BatchState, int, np.ndarray], str | None]
"""Changes attribute values in place for the acting agent in the states ``rows``;
returns an event label (e.g. ``"wall"``) that the reward function counts, or None."""


@dataclass(frozen=True)
class Rule:
    """<condition, effect, prob>, triggered by one individual action.

    The condition is a conjunction of literals (term, required truth value).
    """

    name: str
    action: int
    condition: tuple[tuple[Term, bool], ...]
    effect: Effect
    prob: float = 1.0
    local: bool = False
    """Its condition and effect read and write only the acting agent's own object
    (a move): the engine then tabulates it once over every object state."""

    def holds(self, state: BatchState, agent: int, rows: np.ndarray) -> np.ndarray:
        ok = np.ones(len(rows), dtype=bool)
        for term, want in self.condition:
            ok &= term(state, agent, rows) == want
        return ok


Reward = Callable[[BatchState, np.ndarray, dict[str, np.ndarray]], np.ndarray]
"""R(s', rows, events): the reward every agent receives (cooperative domain), one per
row. The rules' events (counts per row) carry what the reward needs of s (Goldmine
counts gold taken and wall hits)."""


@dataclass
class MOOMDP:
    """A multiagent object-oriented MDP with one agent class.

    Attributes:
        classes: every object class, in the order keys are built.
        agent_class: the class whose objects are the agents, in agent order.
        static_objects: objects of static classes, fixed for the whole run.
        actions: names of the individual actions; an action is its index.
        rules: the rules of D, in priority order per action.
        reward: the common reward function.
        terminal: the terminal-state test.
    """

    classes: tuple[ObjectClass, ...]
    agent_class: str
    static_objects: Mapping[str, list[list[int]]]
    actions: tuple[str, ...]
    rules: tuple[Rule, ...]
    reward: Reward
    terminal: Callable[[BatchState, np.ndarray], np.ndarray]
    _by_action: dict[int, tuple[Rule, ...]] = field(init=False, repr=False)
    _agent_objects: ObjectClass = field(init=False, repr=False)
    _tables: tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._by_action = {a: tuple(r for r in self.rules if r.action == a) for a in range(len(self.actions))}
        self._agent_objects = next(c for c in self.classes if c.name == self.agent_class)
        self._tables = self._tabulate()

    @property
    def dynamic_classes(self) -> tuple[ObjectClass, ...]:
        return tuple(c for c in self.classes if not c.static)


    def _tabulate(self) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """For the actions whose rules are all local and certain: the next own object
        state and the events, per (action, own object code), found by running those
        rules once on a batch holding every object state."""
        values = np.array(self._agent_objects.values)
        n_actions, rows = len(self.actions), np.arange(len(values))
        certain = [all(r.local and r.prob == 1 for r in rules) for rules in self._by_action.values()]
        tabulated = np.array(certain)
        following = np.repeat(values[None], n_actions, axis=0)
        events: dict[str, np.ndarray] = {}
        for action in np.flatnonzero(tabulated).tolist():
            batch = {self.agent_class: values[:, None, :].copy()}
            counts: dict[str, np.ndarray] = {}
            self._apply(batch, 0, rows, self._by_action[action], rows, counts, None)
            following[action] = batch[self.agent_class][:, 0]
            for event, n in counts.items():
                events.setdefault(event, np.zeros((n_actions, len(values)), dtype=np.int64))[action] = n
        return tabulated, following, events

    def _apply(
        self,
        state: BatchState,
        agent: int,
        rows: np.ndarray,
        rules: tuple[Rule, ...],
        pending: np.ndarray,
        events: dict[str, np.ndarray],
        rng: np.random.Generator | None,
    ) -> None:
        """Fire, for each position of ``pending`` in ``rows``, the first rule that holds."""
        for rule in rules:
            if not pending.size:
                break
            holds = rule.holds(state, agent, rows[pending])
            fire = pending[holds]
            if rule.prob < 1.0:
                fire = fire[rng.random(fire.size) < rule.prob] if rng else fire[:0]
            if fire.size:
                event = rule.effect(state, agent, rows[fire])
                if event is not None:
                    events.setdefault(event, np.zeros(len(rows), dtype=np.int64))[fire] += 1
            pending = pending[~holds]

    def step_batch(
        self,
        state: BatchState,
        rows: np.ndarray,
        actions: np.ndarray,
        rng: np.random.Generator | None = None,
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Apply one joint action to each state ``rows`` of ``state``, in place.

        Args:
            state: the batch; only the states ``rows`` change.
            rows: indices of the states to step.
            actions: ``(len(rows), agents)``; -1 means the agent does not act.
            rng: draws for rules with a probability below 1 (without it they never fire).

        Returns:
            The reward per row and the events, each a count per row.
        """
        tabulated, following, table_events = self._tables
        ruled = np.flatnonzero(~tabulated).tolist()
        agents, objects = state[self.agent_class], self._agent_objects
        events: dict[str, np.ndarray] = {}
        for agent in range(actions.shape[1]):
            chosen = actions[:, agent]
            local = (chosen >= 0) & tabulated[chosen]
            if local.any():
                at, action = rows[local], chosen[local]
                own = objects.code(agents[at, agent])
                agents[at, agent] = following[action, own]
                for event, table in table_events.items():
                    events.setdefault(event, np.zeros(len(rows), dtype=np.int64))[local] += table[action, own]
            for action in ruled:
                pending = np.flatnonzero(chosen == action)  # positions in rows
                self._apply(state, agent, rows, self._by_action[action], pending, events, rng)
        return self.reward(state, rows, events), events

    def step(self, state: State, joint_action: Sequence[int | None]) -> tuple[float, Counter]:
        """:meth:`step_batch` on one state of plain lists, changed in place; an agent
        whose action is None does not act. Returns (reward, events)."""
        batch = {name: np.array([objs]) for name, objs in state.items()}
        actions = np.array([[-1 if a is None else a for a in joint_action]])
        reward, events = self.step_batch(batch, np.arange(1), actions)
        for name in state:
            state[name][:] = batch[name][0].tolist()
        return float(reward[0]), Counter({e: int(n[0]) for e, n in events.items() if n[0]})


Layout = tuple[tuple[str, int, int], ...]
"""Where each class's objects sit in a row of codes: (class, first column, end)."""


def abstract_state(
    codes: np.ndarray, layout: Layout, agent_class: str, agent: int, abstracted: frozenset[str]
) -> np.ndarray:
    """κ(s, z) for a batch: agent ``agent``'s abstract states as rows of codes.

    ``codes`` holds one state per row, every object as an integer code that sorts
    like the attribute tuple it stands for, placed by ``layout``. The agent keeps its
    identity and own object state (column 0); objects of the abstracted classes
    become a multiset (sorted); objects of other classes keep their ids (their order).
    With ``abstracted`` empty this is the full concrete state, seen from the agent.
    Every class has a fixed object count, so the flat row is unambiguous.
    """
    columns, multisets = _kappa_columns(layout, agent_class, agent, abstracted)
    rows = codes[:, columns]
    for part in multisets:
        rows[:, part].sort(axis=1)
    return rows


@lru_cache(maxsize=256)
def _kappa_columns(
    layout: Layout, agent_class: str, agent: int, abstracted: frozenset[str]
) -> tuple[np.ndarray, tuple[slice, ...]]:
    """The columns of κ's row in ``codes`` order, and the slices of it that are multisets."""
    own = next(start for name, start, _ in layout if name == agent_class) + agent
    columns, multisets = [own], []
    for name, start, end in layout:
        objects = [c for c in range(start, end) if c != own]
        if name in abstracted:
            multisets.append(slice(len(columns), len(columns) + len(objects)))
        columns += objects
    return np.array(columns), tuple(multisets)
