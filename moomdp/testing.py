"""Checks a domain author runs in their own tests: :func:`check_domain`.

In the spirit of Gymnasium's ``check_env`` and PettingZoo's ``parallel_api_test``: it
plays random episodes of the domain and checks, transition by transition, what the
runtime relies on. A failure raises :class:`DomainCheckError` naming the check, the
state and the joint action.
"""

from __future__ import annotations

import copy
import math
import random
from collections.abc import Sequence
from typing import Any

import numpy as np

from moomdp.core import mt19937
from moomdp.core.algorithms import QUIRKS
from moomdp.core.config import RUN_ID
from moomdp.core.domain import DOES_NOT_ACT, Domain
from moomdp.core.formalism import State
from moomdp.core.protocol import RUNNING

MAX_STEPS = 50
"""Steps of a random episode before the checker starts another."""


class DomainCheckError(AssertionError):
    """A domain breaks the contract of :mod:`moomdp.core.domain`; the message says where."""


def check_domain(domain: Domain, transitions: int = 2000, seed: int = 0) -> int:
    """Check ``domain`` over ``transitions`` random transitions; returns how many ran.

    Checked: the layout (classes, counts, agents, abstraction set, ids); that every
    state is in the classes' attribute domains and survives the codec's round trip;
    that ``episode_start`` does not alias the base state; determinism by generator
    (the same draws give the same states, rewards and ends); rewards finite and not
    negative; ``terminal`` a bool that ignores who the abstracted objects are; a
    deterministic step that ignores it too; and, if the domain has a compiled
    transition, that it matches ``step`` on every transition, draws included.

    Raises:
        DomainCheckError: the first check that fails.
    """
    _check_layout(domain)
    codec = domain.codec()
    coded = domain.coded(codec)
    rng = random.Random(seed)
    done = 0
    while done < transitions:
        twin = _twin(rng)
        base = domain.base_state(rng)
        if domain.base_state(twin) != base:
            raise DomainCheckError(f"{domain.name}: base_state is not determined by its generator")
        _check_state(domain, codec, base, "base_state")
        state = _start(domain, base, rng)
        for _ in range(MAX_STEPS):
            joint = _joint(domain, rng)
            where = f"state {state} and joint action {joint}"
            before, again, twin, drawn = copy.deepcopy(state), copy.deepcopy(state), _twin(rng), _twin(rng)
            reward = domain.step(state, joint, rng)
            replayed = domain.step(again, joint, twin)
            if replayed != reward or again != state or twin.getstate() != rng.getstate():
                raise DomainCheckError(
                    f"{domain.name}: step is not determined by its generator, from {where}"
                )
            if not (isinstance(reward, int | float) and math.isfinite(reward) and reward >= 0):
                raise DomainCheckError(
                    f"{domain.name}: reward {reward!r} is not finite and >= 0, from {where}"
                )
            _check_state(domain, codec, state, f"step from {where}")
            ends = domain.terminal(state)
            if not isinstance(ends, bool | np.bool_):
                raise DomainCheckError(f"{domain.name}: terminal returned {ends!r}, not a bool, for {state}")
            _check_symmetry(domain, before, joint, where)
            if coded is not None:
                _check_coded(
                    domain, codec, coded, before, joint, (drawn, rng), reward, state, bool(ends), where
                )
            done += 1
            if ends or done >= transitions:
                break
    return done


def _twin(rng: random.Random) -> random.Random:
    """A generator that draws what ``rng`` would, leaving ``rng`` where it was."""
    twin = random.Random()
    twin.setstate(rng.getstate())
    return twin


def _check_layout(domain: Domain) -> None:
    name = domain.name
    classes = [c.name for c in domain.classes]
    if not classes or len(set(classes)) != len(classes):
        raise DomainCheckError(f"{name}: classes must be non-empty and distinct, not {classes}")
    if set(domain.counts) != set(classes) or any(n < 1 for n in domain.counts.values()):
        raise DomainCheckError(
            f"{name}: counts {dict(domain.counts)} must give each class at least one object"
        )
    if not domain.agents:
        raise DomainCheckError(f"{name}: no agents")
    ids = [a.id for a in domain.agents]
    if len(set(ids)) != len(ids) or not all(RUN_ID.match(i) for i in ids) or "saql" in ids:
        raise DomainCheckError(f"{name}: agent ids {ids} must be distinct, 1-64 of A-Z a-z 0-9 _ -, not saql")
    objects = [(a.cls, a.index) for a in domain.agents]
    for agent in domain.agents:
        if agent.cls not in domain.counts or not 0 <= agent.index < domain.counts[agent.cls]:
            raise DomainCheckError(f"{name}: agent {agent.id} is not an object of the domain")
        if not agent.actions or len(agent.actions) > 254:
            raise DomainCheckError(f"{name}: agent {agent.id} must have 1-254 actions")
    if len(set(objects)) != len(objects):
        raise DomainCheckError(f"{name}: two agents are the same object")
    if not domain.abstracted <= set(classes):
        raise DomainCheckError(f"{name}: abstracted {set(domain.abstracted)} names a class it does not have")
    unknown = set(domain.quirks) - set(QUIRKS)
    if unknown:
        raise DomainCheckError(f"{name}: quirks {sorted(unknown)} are not among {sorted(QUIRKS)}")


def _check_state(domain: Domain, codec: Any, state: State, where: str) -> None:
    name = domain.name
    for c in domain.classes:
        objs = state.get(c.name)
        if not isinstance(objs, list) or len(objs) != domain.counts[c.name]:
            raise DomainCheckError(
                f"{name}: {where}: class {c.name} must have {domain.counts[c.name]} objects"
            )
        allowed = c.object_states()
        for i, o in enumerate(objs):
            if not isinstance(o, list) or tuple(o) not in allowed:
                raise DomainCheckError(
                    f"{name}: {where}: {c.name} {i} is {o!r}, outside its attributes' values"
                )
    if set(state) != set(domain.counts):
        raise DomainCheckError(f"{name}: {where}: classes {sorted(state)} are not the domain's")
    decoded = codec.attributes(codec.code(state))
    if {k: [list(o) for o in v] for k, v in decoded.items()} != state:
        raise DomainCheckError(f"{name}: {where}: the codec's round trip changes {state}")


def _start(domain: Domain, base: State, rng: random.Random) -> State:
    kept = copy.deepcopy(base)
    twin = _twin(rng)
    state = domain.episode_start(base, rng)
    if domain.episode_start(copy.deepcopy(kept), twin) != state:
        raise DomainCheckError(f"{domain.name}: episode_start is not determined by its generator")
    _check_state(domain, domain.codec(), state, "episode_start")
    lists = {id(objs) for objs in base.values()} | {id(o) for objs in base.values() for o in objs}
    if any(id(objs) in lists or any(id(o) in lists for o in objs) for objs in state.values()):
        raise DomainCheckError(
            f"{domain.name}: episode_start's state shares object lists with the base state"
        )
    return state


def _joint(domain: Domain, rng: random.Random) -> list[int | None]:
    joint: list[int | None] = [rng.randrange(len(a.actions)) for a in domain.agents]
    if domain.algorithms is None or "saql" in domain.algorithms:  # one agent at a time happens too
        if rng.random() < 0.2:
            mover = rng.randrange(len(joint))
            joint = [u if i == mover else None for i, u in enumerate(joint)]
    return joint


def _permuted(domain: Domain, state: State, rng: random.Random) -> State:
    """``state`` with the objects of each abstracted class that no agent is shuffled."""
    agents = {a.cls for a in domain.agents}
    out = copy.deepcopy(state)
    for name in domain.abstracted - agents:
        rng.shuffle(out[name])
    return out


def _multisets(domain: Domain, state: State) -> dict[str, list]:
    return {k: sorted(v) if k in domain.abstracted else v for k, v in state.items()}


def _check_symmetry(domain: Domain, before: State, joint: Sequence[int | None], where: str) -> None:
    """Who the abstracted objects are must not matter to ``terminal``, nor to a step
    that draws nothing: not to its reward, nor to the multisets it leads to."""
    shuffled = _permuted(domain, before, random.Random(len(str(before))))
    if domain.terminal(shuffled) != domain.terminal(before):
        raise DomainCheckError(
            f"{domain.name}: terminal depends on who the abstracted objects are, at {before}"
        )
    a, rng = copy.deepcopy(before), random.Random(1)
    reward = domain.step(a, joint, rng)
    if rng.getstate() != random.Random(1).getstate():
        return  # a step that draws: the same only in distribution
    result = copy.deepcopy(shuffled)
    reward_shuffled = domain.step(result, joint, random.Random(1))
    if reward_shuffled != reward or _multisets(domain, result) != _multisets(domain, a):
        raise DomainCheckError(
            f"{domain.name}: the step depends on who the abstracted objects are, from {where}"
        )


def _check_coded(
    domain: Domain,
    codec: Any,
    coded: Any,
    before: State,
    joint: Sequence[int | None],
    generators: tuple[random.Random, random.Random],
    reward: float,
    after: State,
    ends: bool,
    where: str,
) -> None:
    drawn, rng = generators  # the generator before step() drew, and after
    objects = {name: np.array([codes], codec.dtype[name]) for name, codes in codec.code(before).items()}
    coded_joint = np.array([[DOES_NOT_ACT if u is None else u for u in joint]], np.int64)
    rewards, terminal = np.zeros(1), np.zeros(1, np.bool_)
    mt, pos = mt19937.streams(1)
    mt19937.load(mt, pos, 0, drawn.getstate())
    slots, done = np.zeros(1, np.int64), np.array([RUNNING])
    coded.kernel(slots, coded_joint, done, tuple(objects.values()), rewards, terminal, mt, pos, coded.tables)
    got = codec.attributes({name: codes[0].tolist() for name, codes in objects.items()})
    got = {k: [list(o) for o in v] for k, v in got.items()}
    if coded.draws and mt19937.state_of(mt, pos, 0) != rng.getstate():
        raise DomainCheckError(
            f"{domain.name}: the compiled transition draws otherwise than step() from {where}"
        )
    if got != after or rewards[0] != reward or bool(terminal[0]) != ends:
        raise DomainCheckError(
            f"{domain.name}: the compiled transition differs from step() from {where}: "
            f"it gives {got}, reward {rewards[0]}, terminal {bool(terminal[0])}; step() gives "
            f"{after}, reward {reward}, terminal {ends}"
        )
