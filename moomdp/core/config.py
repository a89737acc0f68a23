"""The run configuration: what the orchestrator announces and every component obeys."""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from moomdp.core import registry
from moomdp.core.algorithms import (
    ALGORITHMS,
    SHARE_NODES,
    Role,
    hosted,
    known,
    roles,
    shares_nodes,
    unsupported,
)
from moomdp.core.domain import Domain
from moomdp.core.protocol import NO_ACTION

RUN_ID = re.compile(r"^[A-Za-z0-9_-]{1,64}$")
"""A run id, or a component's id: one chunk of a key expression, no wildcards."""
MAX_TRIALS = 10_000
"""Trials per algorithm: every agent holds a generator and a table per trial, so a size
that cannot fit is refused here, before any component allocates for it."""
MAX_EPISODES = 10**9
"""Learning episodes per trial; with the evaluations, episode numbers fit the wire's 32 bits."""
U32 = 2**32
"""Trial, episode and step numbers, and step caps, travel as 32-bit unsigned integers."""
MAX_SEED = 2**63 - 1
MAX_STARTS = 100_000
"""Fixed evaluation starts: every env server holds them all."""


class ConfigError(ValueError):
    """A configuration a user gave that cannot run; the message says why."""


@dataclass(frozen=True)
class RunConfig:
    """One experiment: an algorithm on a domain, for some trials and episodes."""

    run_id: str = "goldmine"
    """Names the run's key space ``moomdp/<run_id>/**``; must match on every component."""
    algorithm: str = "dooq"
    """Learner: ``dooq``, or a baseline: ``dql``, ``iql``, ``maql``, ``saql``, ``random``, or your
    own as ``MODULE:CLASS`` (:mod:`moomdp.learners.learner`); or learners that share their nodes
    (:data:`~moomdp.core.algorithms.SHARE_NODES` and your own), comma-separated, each on the
    same trials."""
    trials: int = 5
    """Independent trials (of each algorithm); trial i has its own base state and
    generators, the same for every algorithm."""
    first_trial: int = 0
    """Number of the first trial (a run does trials first_trial, first_trial + 1, ...)."""
    episodes: int = 300
    """Learning episodes per trial."""
    eval_every: int = 100
    """An evaluation after every this many learning episodes."""
    eval_episodes: int = 1
    """Greedy episodes per evaluation; results.csv has their means, one row per evaluation."""
    eval_starts: int = 0
    """0: an evaluation episode starts as a learning one does, drawn from the trial's
    generator; N: from one of N starts drawn once from the run's seed, the same for every
    trial and algorithm (an evaluation's j-th episode from start j mod N, its objects
    shuffled within each class by a generator of the trial and episode)."""
    eval_at_start: bool = False
    """Evaluate once more before the first learning episode."""
    eval_early: bool = False
    """Run each evaluation before the last learning episode of its block instead of after
    it, its row keeping the block's label (the original Goldmine SAQL's schedule: the row
    labelled 100 after 99 learning episodes)."""
    eval_cap: int = 500
    """Step cap of an evaluation episode."""
    learn_cap: int = 0
    """Step cap of a learning episode (0: none, as in the paper)."""
    seed: int = 0
    """Run seed; every generator derives from (seed, trial, component)."""
    domain: str = "goldmine"
    """The registered domain (:mod:`moomdp.core.registry`)."""
    domain_args: dict[str, Any] = field(default_factory=dict)
    """The domain's parameters (its ``Params`` fields); those not given take their
    defaults, and the configuration records every one."""
    parallel_trials: int = 0
    """Trials stepped together in one message (0: all); never changes the results."""
    checkpoint_every: int = 0
    """A consistent checkpoint of every component after every this many episodes
    (0: none); a component that dies is then rolled back to it, not fatal."""
    time_limit: float = 0.0
    """Wall-clock seconds per trial before it stops early (0: none; not deterministic)."""
    gamma: float = 0.9
    """Discount factor."""
    epsilon: float = 0.1
    """Exploration rate of learning episodes."""
    alpha: float = 0.2
    """Learning rate of the Q-learning baselines (IQL, MAQL, SAQL)."""

    def __post_init__(self) -> None:
        evaluations = self.episodes // max(self.eval_every, 1) + self.eval_at_start
        checks = [
            (RUN_ID.match(self.run_id) is not None, "run id must be 1-64 of A-Z a-z 0-9 _ -"),
            (
                all(map(known, self.algorithms)),
                f"algorithm must be one of {', '.join(ALGORITHMS)}, or a learner of your own as MODULE:CLASS",
            ),
            (
                len(set(self.algorithms)) == len(self.algorithms)
                and (len(self.algorithms) == 1 or all(map(shares_nodes, self.algorithms))),
                f"only {', '.join(SHARE_NODES)} and learners of your own share a run "
                "(their nodes are alike: one per agent)",
            ),
            (1 <= self.trials <= MAX_TRIALS, f"trials must be between 1 and {MAX_TRIALS:,}"),
            (self.first_trial >= 0, "first-trial must be non-negative"),
            (
                self.first_trial + self.trials * len(self.algorithms) <= U32,
                f"first-trial plus the run's trials must stay below {U32:,} (32-bit trial numbers)",
            ),
            (1 <= self.episodes <= MAX_EPISODES, f"episodes must be between 1 and {MAX_EPISODES:,}"),
            (self.eval_every >= 1, "eval-every must be at least 1"),
            (
                1 <= self.eval_episodes <= MAX_EPISODES,
                f"eval-episodes must be between 1 and {MAX_EPISODES:,}",
            ),
            (0 <= self.eval_starts <= MAX_STARTS, f"eval-starts must be between 0 and {MAX_STARTS:,}"),
            (
                self.episodes + evaluations * self.eval_episodes < U32,
                f"a trial's episodes must stay below {U32:,}",
            ),
            (1 <= self.eval_cap < U32, f"eval-cap must be between 1 and {U32 - 1:,}"),
            (0 <= self.learn_cap < U32, f"learn-cap must be between 0 and {U32 - 1:,}"),
            (0 <= self.seed <= MAX_SEED, f"seed must be between 0 and {MAX_SEED} (2**63 - 1)"),
            (self.parallel_trials >= 0, "parallel-trials must be non-negative"),
            (self.time_limit >= 0, "time-limit must be non-negative"),
            (self.checkpoint_every >= 0, "checkpoint-every must be non-negative"),
            (0 < self.gamma <= 1, "gamma must be in (0, 1]"),
            (0 <= self.epsilon <= 1, "epsilon must be in [0, 1]"),
            (0 < self.alpha <= 1, "alpha must be in (0, 1]"),
        ]
        for ok, message in checks:
            if not ok:
                raise ConfigError(message)
        if not isinstance(self.domain_args, dict):
            raise ConfigError("domain-args must be a map of parameter names to values")
        try:
            params = registry.params(self.domain, self.domain_args)
        except registry.DomainError as exc:
            raise ConfigError(str(exc)) from None
        object.__setattr__(self, "domain_args", dataclasses.asdict(params))
        for algorithm in self.algorithms:
            why = unsupported(algorithm, self.domain_model)
            if why:
                raise ConfigError(why)
        if max(r.n_actions for r in self.roles) >= NO_ACTION:
            raise ConfigError(f"{self.algorithm} on {self.domain} has too many actions for one byte")

    @cached_property
    def domain_model(self) -> Domain:
        """The domain of the run, built from its parameters."""
        return registry.make(self.domain, self.domain_args, self.gamma)

    @cached_property
    def algorithms(self) -> tuple[str, ...]:
        return tuple(self.algorithm.split(","))

    @property
    def hosted_learners(self) -> tuple[str, ...]:
        """The learners of your own (``MODULE:CLASS``) among the algorithms."""
        return tuple(filter(hosted, self.algorithms))

    @property
    def slots(self) -> int:
        """Trials of every algorithm: the run's trials on the wire."""
        return self.trials * len(self.algorithms)

    @cached_property
    def trial_numbers(self) -> range:
        """The run's trials on the wire: first_trial + a * trials + i is trial first_trial + i
        of the a-th algorithm (just first_trial + i with one algorithm)."""
        return range(self.first_trial, self.first_trial + self.slots)

    def trial_of(self, number: int) -> tuple[str, int]:
        """(algorithm, trial) that a trial on the wire stands for."""
        a, i = divmod(number - self.first_trial, self.trials)
        return self.algorithms[a], self.first_trial + i

    def trial_label(self, number: int) -> str:
        """A trial on the wire as summary.json names it: ``7``, or ``dql/7`` with several
        algorithms."""
        algorithm, trial = self.trial_of(number)
        return f"{algorithm}/{trial}" if len(self.algorithms) > 1 else str(trial)

    @property
    def batch(self) -> int:
        """Trials in flight at once."""
        return min(self.slots, self.parallel_trials or self.slots)

    @cached_property
    def roles(self) -> tuple[Role, ...]:
        """The agent nodes this run needs, in agent order: the first algorithm's (those
        that share a run have the same nodes), receiving the joint action if any of
        the algorithms learns from it."""
        joint = bool(self.observes_joint.any())
        nodes = roles(self.algorithms[0], self.domain_model)
        return tuple(dataclasses.replace(r, observes_joint=joint) for r in nodes)

    @cached_property
    def observes_joint(self) -> np.ndarray:
        """Per trial on the wire (minus first_trial), whether its algorithm learns from
        the joint action: the only trials whose joint actions go to the agent nodes."""
        joint = [roles(a, self.domain_model)[0].observes_joint for a in self.algorithms]
        return np.repeat(np.array(joint, np.bool_), self.trials)

    @cached_property
    def agent_ids(self) -> tuple[str, ...]:
        return tuple(r.id for r in self.roles)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Any) -> RunConfig:
        """Strict inverse of :meth:`to_dict`: unknown or mistyped fields are errors."""
        if not isinstance(data, dict):
            raise ConfigError("run configuration is not a map")
        fields = {f.name: f for f in dataclasses.fields(cls)}
        unknown = set(data) - set(fields)
        if unknown:
            raise ConfigError(f"unknown configuration fields: {', '.join(sorted(map(str, unknown)))}")
        for name, value in data.items():
            kind = fields[name].type
            want = {"str": str, "int": int, "float": (int, float), "bool": bool, "dict[str, Any]": dict}[kind]
            if not isinstance(value, want) or (isinstance(value, bool) and kind != "bool"):
                raise ConfigError(f"configuration field {name} has the wrong type")
        return cls(**data)
