"""What each learner is, in one place: its agent nodes, what each one moves, sees
and learns with. Everything else in the runtime is the same for all of them.

    dooq   one node per miner; κ with other miners and gold as multisets; DOO-Q
    dql    one node per miner; the full concrete state; DOO-Q's update and policy
    maql   one node per miner; DOO-Q's κ; Q over joint actions (alpha 0.2), so the
           node also receives the joint action on ``joint``
    saql   one node moving every miner, one miner per step; miners with identities,
           gold as a multiset; Q over (miner, move) pairs (alpha 0.2)
"""

from __future__ import annotations

from dataclasses import dataclass

from moomdp.goldmine import GoldmineSpec

ALGORITHMS = ("dooq", "dql", "maql", "saql")
SHARE_NODES = ("dooq", "dql", "maql")
"""Learners with the same nodes (one per miner, each sending its own miner's move), so
one run can hold trials of each: its ticks, the fixed cost of a distributed run, then
serve them all. Each node holds one :class:`~moomdp.agent.LearningAgent` per learner;
with MAQL among them, the nodes also receive the joint actions of MAQL's trials, and
only of those."""
ALPHA = 0.2
MAX_JOINT_ACTIONS = 3125
"""MAQL's row holds a value per joint action (q ** miners): 5 actions, up to 5 miners."""


@dataclass(frozen=True)
class Role:
    """One agent node of a run."""

    id: str
    miners: tuple[int, ...]
    """The miners it moves; with several, one per step."""
    n_actions: int
    """The range of the action it sends."""
    view: int
    """The miner whose viewpoint κ takes (SAQL: miner 0, with every miner kept)."""
    abstracted: frozenset[str]
    """Classes whose objects lose their ids in its key."""
    observes_joint: bool
    """Whether it receives the joint action (MAQL only)."""

    def moves(self, action: int) -> tuple[int, int]:
        """(miner, individual action) that ``action`` stands for."""
        q = self.n_actions // len(self.miners)
        return self.miners[action // q], action % q


def roles(algorithm: str, spec: GoldmineSpec) -> tuple[Role, ...]:
    """The agent nodes of ``algorithm`` on ``spec``, in agent order."""
    q, m = spec.n_actions, spec.miners
    if algorithm == "saql":
        return (Role("saql", tuple(range(m)), q * m, 0, frozenset({"gold"}), False),)
    abstracted = frozenset() if algorithm == "dql" else frozenset({"miner", "gold"})
    return tuple(Role(f"miner-{i}", (i,), q, i, abstracted, algorithm == "maql") for i in range(m))
