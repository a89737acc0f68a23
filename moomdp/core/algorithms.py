"""What each learner is, in one place: its agent nodes, what each one moves, sees
and learns with. Everything else in the runtime is the same for all of them.

    dooq   one node per agent; κ with the domain's abstraction set z; DOO-Q
    dql    one node per agent; the full concrete state; DOO-Q's update and policy
    iql    one node per agent; DOO-Q's κ; independent Q-learning (``RunConfig.alpha``)
           over its own actions
    maql   one node per agent; DOO-Q's κ; Q over joint actions (``alpha``), so the
           node also receives the joint action on ``joint``
    saql   one node moving every agent: one agent per step, over (agent, action) pairs, or,
           on a domain that sets ``joint_central``, all of them every step, over joint
           actions; its key keeps the agents' identities and makes the other classes of z
           multisets, or on a partially observable domain is every agent's κ in agent
           order; Q-learning (``alpha``)
    random one node per agent, moving at random: no table, the baseline of no learning
    MODULE:CLASS
           one node per agent; your own :class:`~moomdp.learners.learner.Learner`, given DOO-Q's
           κ and the concrete state
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from moomdp.core.domain import Domain

ALGORITHMS = ("dooq", "dql", "iql", "maql", "saql", "random")
SHARE_NODES = ("dooq", "dql", "iql", "maql", "random")
"""Learners with the same nodes (one per agent, each sending its own agent's action),
so one run can hold trials of each: its ticks, the fixed cost of a distributed run,
then serve them all. Each node holds one :class:`~moomdp.learners.agent.LearningAgent` per
learner; with MAQL among them, the nodes also receive the joint actions of MAQL's
trials, and only of those."""
LEARNER = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*:[A-Za-z_]\w*$")
"""A learner of your own, named ``MODULE:CLASS`` (:mod:`moomdp.learners.learner`); its nodes
are like independent Q-learning's, so it shares a run with those of SHARE_NODES."""
QUIRKS = {
    "first-visit-reward": "a state-action's first update sets it to the reward alone, bootstrapping nothing",
    "cache-on-prior-tie": "DOO-Q's cache: an update that raises Q(s, a) sets pi(s) to a only if two actions "
    "tied at the row's maximum before it, else clears pi(s); greedy actions without pi(s), and every "
    "learning episode's, are an argmax of Q with ties drawn at random",
    "blind-moves-at-random": "DOO-Q and DQL move at random, in evaluations too, while they see nothing",
    "maql-first-agent-learns": "MAQL: only the first agent reads its table; the others move at random, their "
    "tables keyed by the joint action's components from their own on",
    "own-class-unseen-last": "outside z, the other objects of the agent's own class are listed seen ones "
    "first, in id order, then the unseen ones",
    "maql-actions-by-object": "MAQL: a joint action names the object each agent's targeted action acts on "
    "in the state it is taken in (Domain.targeted; on nothing, or on the lowest-id object), and the max and "
    "argmax over a state's joint actions count only those that fit it",
    "saql-updates-by-name": "SAQL (one agent a step): it acts over the (agent, action) pairs applicable in "
    "a state (Domain.available), a targeted action listed once per object it acts on, and an update goes to "
    "the first applicable pair of the same action in agent order",
    "maql-learns-in-evaluations": "MAQL updates its table in evaluation episodes too, which only stop "
    "exploring",
}
"""Departures from the paper's learners that a domain may ask for (``Domain.quirks``),
to run as a published code did; each is a switch of the agents' kernels."""
MAX_JOINT_ACTIONS = 3125
"""A row over joint actions (MAQL's, and SAQL's on a ``joint_central`` domain) holds a
value per joint action (q ** agents): 5 actions, up to 5 agents."""


@dataclass(frozen=True)
class Role:
    """One agent node of a run."""

    id: str
    agents: tuple[int, ...]
    """The agents it moves (their indices in agent order); with several, one per step."""
    actions: tuple[int, ...]
    """How many actions each of those agents has."""
    views: tuple[int, ...]
    """The columns (object positions, class after class) whose viewpoints its key takes,
    one κ after another: its agent's object (SAQL: the first agent's, with every agent
    kept; on a partially observable domain every agent's, each seeing what it sees)."""
    abstracted: frozenset[str]
    """Classes whose objects lose their ids in its key."""
    observes_joint: bool
    """Whether it receives the joint action (MAQL only)."""
    joint: bool = False
    """Whether its action moves all its agents at once (a joint action, first agent's
    component most significant) rather than one of them."""

    @property
    def n_actions(self) -> int:
        """The range of the action it sends: its agents' actions one after another, or
        their joint actions."""
        return math.prod(self.actions) if self.joint else sum(self.actions)

    def moves(self, action: int) -> tuple[tuple[int, int], ...]:
        """The (agent, individual action) pairs that ``action`` stands for."""
        if not 0 <= action < self.n_actions:
            raise ValueError("action out of range")
        if self.joint:
            pairs = []
            for agent, count in reversed(tuple(zip(self.agents, self.actions))):
                action, move = divmod(action, count)
                pairs.append((agent, move))
            return tuple(reversed(pairs))
        for agent, count in zip(self.agents, self.actions):
            if action < count:
                return ((agent, action),)
            action -= count
        raise AssertionError("unreachable")


def hosted(algorithm: str) -> bool:
    """Whether ``algorithm`` names a learner of your own rather than a built-in one."""
    return LEARNER.match(algorithm) is not None


def known(algorithm: str) -> bool:
    """Whether ``algorithm`` is a built-in learner or names one of your own."""
    return algorithm in ALGORITHMS or hosted(algorithm)


def shares_nodes(algorithm: str) -> bool:
    """Whether ``algorithm`` can share a run with others (see :data:`SHARE_NODES`)."""
    return algorithm in SHARE_NODES or hosted(algorithm)


def unsupported(algorithm: str, domain: Domain) -> str:
    """Why ``domain`` cannot host ``algorithm`` ("" if it can)."""
    if hosted(algorithm):
        return ""
    unknown = sorted(set(domain.quirks) - set(QUIRKS))
    if unknown:  # a switch no kernel has would run the paper's learner under another's name
        return f"domain {domain.name} asks for quirks no learner has: {', '.join(unknown)}"
    if domain.algorithms is not None and algorithm not in domain.algorithms:
        supported = ", ".join(domain.algorithms)
        return f"domain {domain.name} does not support {algorithm} (it supports {supported})"
    counts = [len(a.actions) for a in domain.agents]
    if algorithm == "maql" and "maql-actions-by-object" in domain.quirks:
        why = _targeted_unsupported(domain)
        if why:
            return f"domain {domain.name}: maql-actions-by-object {why}"
        counts = [n + domain.counts[domain.targeted[1]] for n in counts]  # type: ignore[index]
    if algorithm == "saql" and "saql-updates-by-name" in domain.quirks:
        why = "" if not domain.joint_central else "moves one agent a step, not all at once"
        why = why or _targeted_unsupported(domain)
        if why or len(set(counts)) > 1:
            return f"domain {domain.name}: saql-updates-by-name {why or 'needs agents with the same actions'}"
    if algorithm == "maql" or (algorithm == "saql" and domain.joint_central):
        if len(set(counts)) > 1:
            return f"{algorithm} needs every agent to have the same number of actions"
        if math.prod(counts) > MAX_JOINT_ACTIONS:
            return (
                f"{algorithm} on {len(counts)} agents has {math.prod(counts):,} joint actions per state; "
                f"at most {MAX_JOINT_ACTIONS:,}"
            )
    return ""


def _targeted_unsupported(domain: Domain) -> str:
    """Why maql-actions-by-object cannot label ``domain``'s joint actions ("" if it can)."""
    if domain.targeted is None:
        return "needs a targeted action (Domain.targeted)"
    action, cls = domain.targeted
    if cls not in domain.counts or any(action not in a.actions for a in domain.agents):
        return f"needs class {cls} and action {action} for every agent"
    first = domain.column(domain.agents[0])
    if [domain.column(a) for a in domain.agents] != list(range(first, first + len(domain.agents))):
        return "needs the agents to be the objects of one class, in agent order"
    return ""


def roles(algorithm: str, domain: Domain) -> tuple[Role, ...]:
    """The agent nodes of ``algorithm`` on ``domain``, in agent order."""
    agents = domain.agents
    counts = tuple(len(a.actions) for a in agents)
    if algorithm == "saql":
        if domain.partial:
            views, abstracted = tuple(map(domain.column, agents)), domain.abstracted
        else:
            views, abstracted = (domain.column(agents[0]),), domain.abstracted - {a.cls for a in agents}
        everyone = tuple(range(len(agents)))
        return (Role("saql", everyone, counts, views, abstracted, False, domain.joint_central),)
    abstracted = frozenset() if algorithm == "dql" else domain.abstracted
    return tuple(
        Role(a.id, (i,), (counts[i],), (domain.column(a),), abstracted, algorithm == "maql")
        for i, a in enumerate(agents)
    )
