"""The fused engine: a run in one process with no bus, each episode's ticks in one
compiled loop.

A tick of the components is seven messages handled in Python around four compiled
calls, which costs more than a whole step of a plain Python script; batched trials
share that cost, one trial pays it every step. The fused engine runs the same parts
that a lockstep tick runs, in the same order: the env server's :class:`Environments`
and its kernels, the domain's compiled transition (:class:`CodedDynamics`), each
agent's :class:`LearningAgent` with its own Q-table, generator and ``learn_entries``
kernel; but a whole episode's ticks in one compiled call, back in Python only when the
episode ends or the Q-tables must grow. A tick's entries are what a state message
carries; each agent's learner answers with its own action and never sees another
agent's (but for MAQL's, which learn from the joint action a state message carries).
Trials run one after another, which gives every trial the numbers it has in any
batch (a trial's numbers depend only on its own episode sequence), so results.csv is
the components' byte for byte (``tests/test_fused.py``).

What it leaves out is what the components are for: processes, hosts, messages and
their checks, checkpoints and recovery. It runs the built-in learners on a domain with
a compiled transition; :func:`unsupported` says why it cannot run a configuration.
"""

from __future__ import annotations

import logging
import operator
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

import numpy as np
from numba import literal_unroll

from moomdp.core.compiled import kernel_with
from moomdp.core.config import RunConfig
from moomdp.core.domain import CodedDynamics
from moomdp.core.evaluation_starts import EvaluationStarts
from moomdp.core.results import Evaluations, Row, run_summary
from moomdp.core.schedule import trial_schedule
from moomdp.core.step_messages import gather
from moomdp.learners.agent import CODE, NO_JOINT, Entries, LearningAgent, learn_entries
from moomdp.runtime.component import RunError
from moomdp.runtime.episode import Environments, joint_actions, move_table, record

TICKS_PER_CALL = 1024
"""Ticks one compiled call runs at most: the agents' tables hold room for as many new
rows (a tick adds at most one per agent) before each call."""


def unsupported(config: RunConfig, dynamics: CodedDynamics | None) -> str:
    """Why the fused engine cannot run ``config``, whose domain's compiled transition is
    ``dynamics`` ("" if it can)."""
    if config.hosted_learners:
        return (
            f"the fused engine runs the built-in learners, not {config.hosted_learners[0]}: run a learner of "
            "your own with --loopback or over Zenoh"
        )
    if dynamics is None:
        name = config.domain_model.name
        return f"domain {name} has no compiled transition (Domain.coded), which the fused engine runs"
    if config.checkpoint_every:
        return "the fused engine takes no checkpoints: it has no components to recover"
    return ""


class FusedRun:
    """Runs ``config`` to the end in this process (:meth:`run`); its ``rows`` and
    ``summary()`` are the orchestrator's.

    Raises:
        RunError: :func:`unsupported` says why it cannot run ``config``.
    """

    def __init__(self, config: RunConfig) -> None:
        domain = config.domain_model
        starts = EvaluationStarts(domain, config.seed, config.eval_starts) if config.eval_starts else None
        self.envs = envs = Environments(
            domain, config.gamma, config.seed, config.first_trial, config.slots, config.trials, starts,
            config.observes_joint,
        )  # fmt: skip
        why = unsupported(config, envs.dynamics)
        if why:
            raise RunError(why)
        self.config, self.progress = config, None
        self.log = logging.getLogger("moomdp.fused")
        self.schedule = trial_schedule(config)
        self.agents = [
            [LearningAgent(config, a, algorithm) for a in config.agent_ids] for algorithm in config.algorithms
        ]
        self.evaluations = Evaluations(config)
        self.env_steps, self.episodes_done = 0, 0
        self.trial_steps: Counter[int] = Counter()
        self.wall_time: dict[int, float] = {}
        self.run_time = (0.0, 0.0)
        n_agents, n_nodes = len(domain.agents), len(config.agent_ids)
        # a tick's state message, as the kernels read it: written in place, read through
        # read-only views, as an agent reads a message's buffers
        self.u4, self.u1, self.reward = np.zeros((3, 1), np.uint32), np.zeros((2, 1), np.uint8), np.zeros(1)
        self.objects = np.zeros((1, sum(envs.codec.counts.values())), CODE)
        self.joint_in = np.zeros((1, n_agents), np.uint8)  # u_{k-1}, for MAQL
        u4, u1, reward, objects, joint_in = map(
            _read_only, (self.u4, self.u1, self.reward, self.objects, self.joint_in)
        )
        self.entries = Entries(u4[0], u4[1], u4[2], u1[0], reward, u1[1], objects)
        self.joint_read = joint_in
        self.mine = np.arange(1)
        self.answers = [(np.zeros(1, np.uint8), np.zeros(1, np.uint32)) for _ in range(n_nodes)]
        self.learners: tuple = (None, [], ())  # the agents, their tables' arrays, what the kernel takes
        self.episode_ticks = compiled_ticks(envs.dynamics.kernel)
        self.step_tables = envs.dynamics.tables
        self.tick = (
            np.zeros(1, np.int64), move_table(config.roles, n_agents), np.zeros((n_nodes, 1), np.uint8),
            np.zeros((1, n_agents), np.int64), np.zeros(1, np.int64), np.zeros(1), np.zeros(1, np.bool_),
        )  # fmt: skip

    @property
    def rows(self) -> list[Row]:
        """results.csv's rows: one per evaluation."""
        return self.evaluations.rows

    def run(self, progress: Any = None) -> FusedRun:
        """Every trial, one after another; returns itself. ``progress`` (a tqdm bar) is
        updated once per episode."""
        self.progress = progress
        start = time.monotonic()
        for trial in self.config.trial_numbers:
            self._trial(trial)
        self.run_time = (start, time.monotonic())
        self.rows.sort()
        return self

    def _trial(self, trial: int) -> None:
        config, envs = self.config, self.envs
        slot = trial - config.first_trial
        agents = self.agents[slot // config.trials]
        envs.new_trial(slot)
        started = time.monotonic()
        for number, e in enumerate(self.schedule):
            envs.start(slot, number, e.evaluation, e.cap, e.place)
            while not self._ticks(slot, agents):
                pass
            steps = int(envs.step[slot])
            self.env_steps += steps
            self.trial_steps[trial] += steps
            self.episodes_done += 1
            if e.evaluation:  # with the agents' table sizes, averaged as the env server does
                entries = sum(int(sizes[0]) for _, sizes in self.answers) / len(self.answers)
                ret, discounted = float(envs.ret[slot]), float(envs.discounted[slot])
                self.evaluations.add(trial, e, steps, ret, discounted, entries)
            if self.progress is not None:
                self.progress.update(1)
            if config.time_limit and time.monotonic() - started > config.time_limit:
                if number + 1 < len(self.schedule):
                    self.log.warning("trial %d stopped at its time limit after episode %d", trial, number)
                    self.evaluations.open.pop(trial, None)
                break
        self.wall_time[trial] = time.monotonic() - started
        for agent in agents:
            agent.release(slot % config.trials)

    def _ticks(self, slot: int, agents: list[LearningAgent]) -> bool:
        """Up to TICKS_PER_CALL ticks of ``slot``'s episode; whether it ended."""
        for agent in agents:
            agent.table.reserve(TICKS_PER_CALL)
        e = self.envs
        env = (
            e.first, e.gamma, e.episode, e.step, e.evaluation, e.done, e.reward, e.cap, e.ret, e.discounted,
            e.mt, e.pos, e.last_joint, e.publish_joint,
        )  # fmt: skip
        message = (self.u4, self.u1, self.reward, self.objects, self.joint_in, self.entries)
        return self.episode_ticks(
            TICKS_PER_CALL, slot, env, e.classes, self.step_tables, message, self.tick, self._learners(agents)
        )

    def _learners(self, agents: list[LearningAgent]) -> tuple:
        """What ``episode_ticks`` takes of each of ``agents``: made again only when one of
        their tables' arrays was replaced (growing in place keeps them)."""
        tables = [agent.table.arrays() for agent in agents]
        kept_agents, kept_tables, learners = self.learners
        if kept_agents is agents and all(map(operator.is_, tables, kept_tables)):
            return learners
        learners = tuple(
            (
                self.mine, self.joint_read if agent.observes_joint else NO_JOINT, agent.first, agent.track,
                agent.mt, agent.pos, table, agent.values, agent.views, agent.layout, agent.sight,
                agent.acts_on, agent.available, actions, sizes,
            )
            for agent, table, (actions, sizes) in zip(agents, tables, self.answers)
        )  # fmt: skip
        self.learners = (agents, tables, learners)
        return learners

    def summary(self) -> dict[str, Any]:
        """What the run did and how fast, with the orchestrator's keys (no messages)."""
        seconds = self.run_time[1] - self.run_time[0]
        counts = (self.env_steps, self.episodes_done, self.wall_time, self.trial_steps)
        return run_summary(self.config, seconds, *counts) | {"rejected_messages": {}, "dropped_messages": {}}


def _read_only(array: np.ndarray) -> np.ndarray:
    view = array.view()
    view.flags.writeable = False
    return view


def _ticks_keyed_by(identity: str) -> Callable:
    """:func:`episode_ticks`'s Python function, its closure holding ``identity``."""

    def episode_ticks(limit, slot, env, classes, step_tables, message, tick, learners) -> bool:  # fmt: skip
        """Up to ``limit`` lockstep ticks of trial slot ``slot``, as the components run one:
        the state entry (``message``, which ``learners`` read through its read-only
        ``Entries``), each learner's ``learn_entries`` and action, the joint action, then,
        while the episode runs, the domain's step and its record. Returns whether the
        episode ended: its last entry, with its done flag, has been learned from.
        ``step_kernel``, the domain's, is a global of the function (see
        :func:`compiled_ticks`)."""
        identity  # noqa: B018 - a value of the closure, so a part of the disk cache's key
        (
            first, gamma, episode, step, evaluation, done, reward, cap, ret, discounted, mt, pos, last_joint,
            joint_out,
        ) = env  # fmt: skip
        u4, u1, out_reward, codes, joint_in, entries = message
        slots, moves, replies, joint, ended, step_reward, step_terminal = tick
        slots[0] = slot
        for _ in range(limit):
            gather(slots, first, episode, step, evaluation, done, reward, u4, u1, out_reward)
            column = 0
            for objects in literal_unroll(classes):
                for o in range(objects.shape[1]):
                    codes[0, column] = objects[slot, o]
                    column += 1
            if joint_out:  # u_{k-1}, which only a learner over joint actions reads
                for k in range(joint_in.shape[1]):
                    joint_in[0, k] = last_joint[slot, k]
            for a in range(len(learners)):
                (
                    mine, seen, own_first, track, own_mt, own_pos, table, settings, views, layout, sight,
                    acts_on, available, actions, sizes,
                ) = learners[a]  # fmt: skip
                learn_entries(
                    entries, mine, seen, own_first, track, own_mt, own_pos, table, settings, views, layout,
                    sight, acts_on, available, actions, sizes,
                )  # fmt: skip
                replies[a, 0] = actions[0]
            if joint_actions(replies, slots, done, moves, joint, ended):
                return True
            if joint_out:
                for k in range(joint.shape[1]):
                    last_joint[slot, k] = joint[0, k]
            step_kernel(slots, joint, done, classes, step_reward, step_terminal, mt, pos, step_tables)  # noqa: F821
            record(slots, step_reward, step_terminal, gamma, step, cap, done, reward, ret, discounted)
        return False

    return episode_ticks


def compiled_ticks(step_kernel: Callable) -> Callable:
    """:func:`episode_ticks <_ticks_keyed_by>` compiled with the domain's ``step_kernel``."""
    return kernel_with(_ticks_keyed_by, step_kernel)
