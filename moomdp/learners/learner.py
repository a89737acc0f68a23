"""The learner interface: your own learning algorithm as an agent node.

The runtime ships DOO-Q and its baselines as compiled learners. Any other learner,
a subclass of :class:`Learner` in a module of yours, runs in their place::

    moomdp run --learner mypackage.mymodule:MyLearner            # a whole run
    moomdp run --algorithm dooq --learner mypackage.mymodule:MyLearner  # both, same trials
    moomdp agent --agent miner-0 --learner mypackage.mymodule:MyLearner  # one node alone

It gets the same runtime as the built-in learners: one agent node per agent, in its
own process over Zenoh or all in one process in loopback, with the same results; it
is seeded from the run seed; checkpoints and ``--resume`` carry its state.
``MODULE:CLASS`` is imported like ``python -c "import MODULE"`` would, with the working
directory on the path after the installed packages.

An agent node imports only the learners its own command line names (``--learner``).
A run configuration, which comes over the bus, can name a learner, but cannot make
a node import code it was not started with.

The contract
    ``__init__(self, setting)``
        A fresh learner of one agent in one trial; :class:`Setting` says which, and
        gives its generator. The node makes one per trial, and a new one when a trial
        restarts.
    ``observe(obs) -> int``
        Called for every step of every episode of the trial, in order, with an
        :class:`Observation`: the agent's view of the state it is in and the reward
        of the step that led there. Return the action to take next, in
        ``range(setting.n_actions)``.

        - ``obs.step == 0``: a new episode starts. Its reward is 0, and there is no
          transition to learn from.
        - ``obs.done`` is ``RUNNING`` while the episode goes on. ``TERMINAL``: the
          episode ended in a terminal state (no value to bootstrap from).
          ``TRUNCATED``: it hit its step cap (the state has a value). In both the
          learner learns from the last step, and its return value is ignored.
        - ``obs.evaluation``: an evaluation episode. The built-in learners act
          greedily in it and learn nothing, so that evaluations measure the policy;
          a learner should do the same.

        Its action alone goes back to the env server. It never sees the actions of
        the other agents: a learner coordinates through the shared reward and the
        state only.
    ``state() -> Any`` and ``load(state)``
        Its learned state (tables, counters), picklable, for checkpoints. The node
        restores the generator of :class:`Setting` itself, so ``state`` need not
        hold it. The default holds nothing, which fits a learner that learns nothing.
    ``size() -> int``
        How big its table is, the ``qtable_entries`` column of results.csv
        (default 0).

A learner is driven one entry at a time in Python: fast enough for a new method, and
far slower than the compiled learners when many trials run in one message.
"""

from __future__ import annotations

import importlib
import sys
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from moomdp.core.domain import Domain
from moomdp.core.protocol import RUNNING, TERMINAL, TRUNCATED

__all__ = ["RUNNING", "TERMINAL", "TRUNCATED", "Learner", "LearnerError", "Observation", "Setting", "load"]


class LearnerError(ValueError):
    """A learner that cannot be loaded or misbehaves; the message says which and why."""


@dataclass(frozen=True)
class Setting:
    """What a learner learns for: one agent of the run's domain, in one trial."""

    agent_id: str
    """The agent's id, the node's name (``miner-0``)."""
    trial: int
    """The trial, as results.csv numbers it."""
    n_actions: int
    """Its actions: ``observe`` returns one of ``range(n_actions)``."""
    gamma: float
    """The run's discount factor."""
    epsilon: float
    """The run's exploration rate for learning episodes."""
    domain: Domain
    """The run's domain (its classes, agents, ``codec()`` to decode codes)."""
    rng: np.random.Generator
    """Its generator, seeded from (run seed, trial, agent id), and carried by
    checkpoints: the only randomness a learner should use."""


class Observation(NamedTuple):
    """One step as the agent sees it."""

    episode: int
    """The trial's episode number (learning and evaluation episodes share it)."""
    step: int
    """Steps taken in the episode so far (0 at its start)."""
    evaluation: bool
    """Whether the episode is an evaluation."""
    reward: float
    """The shared reward of the step that led here (0 at step 0)."""
    done: int
    """``RUNNING``, ``TERMINAL`` or ``TRUNCATED``."""
    kappa: tuple[int, ...]
    """κ(s, z): the agent's own object, then each class's other objects, with the
    classes of the domain's abstraction set sorted (as codes)."""
    objects: tuple[int, ...]
    """The concrete state: every object's code, class after class in the domain's
    order and id order within a class (``setting.domain.codec()`` decodes them)."""


class Learner(ABC):
    """One agent's learner in one trial; see the module docstring for the contract."""

    def __init__(self, setting: Setting) -> None:
        self.setting = setting

    @abstractmethod
    def observe(self, obs: Observation) -> int:
        """Learn from the step that led to ``obs``; return the next action."""

    def state(self) -> Any:
        """The learned state, picklable, for a checkpoint."""
        return None

    def load(self, state: Any) -> None:  # noqa: B027 - a learner that keeps nothing loads nothing
        """Take back a :meth:`state`, into a fresh learner of the same setting."""

    def size(self) -> int:
        """Entries in its table (results.csv's ``qtable_entries``)."""
        return 0


def load(spec: str) -> type[Learner]:
    """The :class:`Learner` subclass that ``spec`` (``MODULE:CLASS``) names.

    Raises:
        LearnerError: it cannot be imported, or is not a Learner subclass.
    """
    module_name, _, class_name = spec.partition(":")
    if "." not in sys.path and "" not in sys.path:
        sys.path.append(".")  # after the installed packages: a checkout here never replaces them
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:  # noqa: BLE001 - any failure of the user's module is the user's to read
        raise LearnerError(f"learner {spec}: cannot import {module_name}: {exc!r}") from None
    cls = getattr(module, class_name, None)
    if not (isinstance(cls, type) and issubclass(cls, Learner)):
        raise LearnerError(f"learner {spec}: {module_name} has no Learner subclass named {class_name}")
    return cls
