"""The MOO-MDP formalism <C, O, U, T, D, R> as a small typed API.

A domain is written as object classes with finite attributes, terms (boolean
functions of the state and the acting agent) and rules <action, condition, effect,
probability>. :meth:`MOOMDP.step` applies a joint action the way the paper does:
the individual actions one after another in agent order, each firing the first of
its rules whose condition holds. :func:`abstract_state` is κ(s, z).

The concrete state is plain data so it can travel over the bus unchanged: a mapping
from class name to that class's objects in id order, each object a list of its
attribute values in the class's attribute order (the object id is its position).
"""

from __future__ import annotations

import random
from collections import Counter
from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from itertools import product

State = dict[str, list[list[int]]]
"""Concrete state: class name -> objects in id order -> attribute values."""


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

    def object_states(self) -> frozenset[tuple[int, ...]]:
        """Every possible object state of this class (for validating received ones)."""
        return frozenset(product(*(a.domain for a in self.attributes)))


Term = Callable[[State, int], bool]
"""A boolean function of the state and the acting agent's index (touch_N, on...)."""

Effect = Callable[[State, int], str | None]
"""Changes attribute values in place for the acting agent; returns an event label
(e.g. ``"wall"``) that the reward function counts, or None."""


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

    def holds(self, state: State, agent: int) -> bool:
        for term, want in self.condition:  # a loop, not all(): this runs for every move
            if term(state, agent) != want:
                return False
        return True


Reward = Callable[[Sequence[int], State, Counter], float]
"""R(u, s', events): the reward every agent receives (cooperative domain). The rules'
events carry what the reward needs of s (Goldmine counts gold taken and wall hits)."""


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
    terminal: Callable[[State], bool]
    _by_action: dict[int, tuple[Rule, ...]] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._by_action = {a: tuple(r for r in self.rules if r.action == a) for a in range(len(self.actions))}

    @property
    def dynamic_classes(self) -> tuple[ObjectClass, ...]:
        return tuple(c for c in self.classes if not c.static)

    def step(
        self, state: State, joint_action: Sequence[int | None], rng: random.Random | None = None
    ) -> tuple[float, Counter]:
        """Apply ``joint_action`` to ``state`` in place; return (reward, events).

        An agent whose action is None does not act. Rules with probability below 1
        draw from ``rng``.
        """
        events: Counter = Counter()
        for agent, action in enumerate(joint_action):
            if action is None:
                continue
            for rule in self._by_action[action]:
                if rule.holds(state, agent):
                    if rule.prob < 1.0 and (rng is None or rng.random() >= rule.prob):
                        break
                    event = rule.effect(state, agent)
                    if event is not None:
                        events[event] += 1
                    break
        return self.reward(joint_action, state, events), events


def abstract_state(
    state: Mapping[str, Sequence[Hashable]],
    agent_class: str,
    agent: int,
    key_classes: Sequence[str],
    abstracted: frozenset[str],
    sight: Callable[[str, Hashable], tuple[int, int]] | None = None,
    ties_by_id: bool = False,
) -> tuple:
    """κ(s, z): agent ``agent``'s abstract state as a flat hashable key.

    ``state`` maps each class to its object states in id order; an object state is
    any hashable, ordered value (an attribute tuple, or an integer code of one). The
    agent keeps its identity and own object state; objects of the abstracted classes
    become a multiset (sorted); objects of other classes keep their ids (their order).
    With ``abstracted`` empty this is the full concrete state, seen from the agent.
    Every class has a fixed object count, so the flat key is unambiguous.

    Under partial observability, ``sight(cls, obj)`` gives (what the agent sees of an
    object of class ``cls``, its rank): the agent's own object reads 0, every other
    object what is seen of it, and a multiset is sorted by rank, then by what is seen,
    or keeps equal ranks in id order with ``ties_by_id`` (see ``Domain.sight``).
    """
    key = [0 if sight else state[agent_class][agent]]
    for name in key_classes:
        objs = state[name]
        if name == agent_class:
            objs = [*objs[:agent], *objs[agent + 1 :]]
        if sight is None:
            key += sorted(objs) if name in abstracted else objs
            continue
        seen = [sight(name, o) for o in objs]
        if name in abstracted:
            seen.sort(key=(lambda s: s[1]) if ties_by_id else (lambda s: (s[1], s[0])))
        key += [s[0] for s in seen]
    return tuple(key)
