"""The environment server: owns the concrete states and steps them in lockstep.

One tick: publish every in-flight trial's objects, last reward and done flag on
``state``, as one column per field; wait until each agent node has answered on its
own ``action/<id>`` key; apply the joint actions to all trials with one call of the
rule engine. A trial whose episode ended is sent once more with its done
flag so the agents learn from the last transition; their answer carries their
Q-table sizes, and the episode's result goes to the orchestrator.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from moomdp.agent import LearningAgent
from moomdp.bus import Bus
from moomdp.component import Participant, RunError
from moomdp.config import RunConfig
from moomdp.episode import TrialEnvironment
from moomdp.goldmine import Goldmine
from moomdp.protocol import (
    ACTION,
    COUNT,
    FLAG,
    FLOAT,
    INT,
    NO_ACTION,
    RUNNING,
    ProtocolError,
    column,
    decode,
    encode,
    field,
    int_row,
)


class EnvServer(Participant):
    """Hosts the environments of every trial in flight."""

    role = ident = "env-server"

    def __init__(self, bus: Bus, run_id: str, timeout: float = 30.0, state_dir: Path | None = None) -> None:
        super().__init__(bus, run_id, timeout, state_dir)
        self.active: dict[int, TrialEnvironment] = {}  # an episode in flight or ending
        self.tick_no = 0
        self.in_tick: list[TrialEnvironment] = []
        self.sent: dict[str, bytes] = {}  # the tick's trial, episode and step columns
        self.running = np.zeros(0, dtype=bool)  # per trial of the tick: episode still running
        self.replies: dict[str, tuple[np.ndarray, np.ndarray]] = {}  # agent -> (actions, entries)
        self.deadline = 0.0
        bus.subscribe(self.keys.episodes, self._on_episodes)
        bus.subscribe(self.keys.actions, self._on_action)

    def configure(self, config: RunConfig) -> None:
        self.domain = Goldmine(config.spec)
        self.codec = LearningAgent.codec(config)
        self.batch = self.domain.batch(len(config.trial_numbers))
        self.slots = {trial: slot for slot, trial in enumerate(config.trial_numbers)}
        self.roles = config.roles
        self.agents = config.agent_ids
        self.action_range = {r.id: r.n_actions for r in config.roles}
        self.publish_joint = any(r.observes_joint for r in config.roles)

    def new_trial(self, trial: int) -> TrialEnvironment:
        return TrialEnvironment(self.domain, self.config.seed, trial, self.batch, self.slots[trial])

    def rewind(self, tick_base: int) -> None:
        self.active, self.in_tick, self.replies = {}, [], {}
        self.tick_no = tick_base

    def _on_episodes(self, key: str, payload: bytes) -> None:
        if self.config is None:
            self.rejections.add(key, "episodes before the configuration")
            return
        try:
            msg = decode(payload, "episodes", self.keys.run_id)
            commands = [int_row(c, 4, "episode command") for c in field(msg, "trials", tuple)]
            if len({c[0] for c in commands}) != len(commands):
                raise ProtocolError("duplicate trial")
            for trial, episode, evaluation, cap in commands:
                if trial not in self.config.trial_numbers or trial in self.released:
                    raise ProtocolError("unknown or finished trial")
                if evaluation not in (0, 1) or cap < 0:
                    raise ProtocolError("bad episode command")
                env = self.trials.get(trial)
                if (env.episode if env else -1) + 1 != episode or trial in self.active:
                    raise ProtocolError("episode out of order")
        except ProtocolError as exc:
            self.rejections.add(key, exc.reason)
            return
        for trial, episode, evaluation, cap in commands:
            if trial not in self.trials:
                self.trials[trial] = self.new_trial(trial)
            self.trials[trial].start(episode, bool(evaluation), cap)
            self.active[trial] = self.trials[trial]
        if not self.in_tick:
            self._publish_tick()

    def _publish_tick(self) -> None:
        self.in_tick = envs = list(self.active.values())
        if not envs:
            return
        self.tick_no += 1
        self.replies = {}
        self.deadline = time.monotonic() + self.timeout
        done = np.array([env.done for env in envs], dtype=FLAG)
        self.running = done == RUNNING
        self.sent = {
            "trial": np.array([env.trial for env in envs], dtype=INT).tobytes(),
            "episode": np.array([env.episode for env in envs], dtype=INT).tobytes(),
            "step": np.array([env.step for env in envs], dtype=INT).tobytes(),
        }
        slots = np.array([env.slot for env in envs])
        self.bus.publish(
            self.keys.state,
            encode(
                "state",
                self.keys.run_id,
                tick=self.tick_no,
                **self.sent,
                evaluation=np.array([env.evaluation for env in envs], dtype=FLAG).tobytes(),
                reward=np.array([env.reward for env in envs], dtype=FLOAT).tobytes(),
                done=done.tobytes(),
                objects=self.codec.encode(self.batch, slots).tobytes(),
            ),
        )

    def _on_action(self, key: str, payload: bytes) -> None:
        agent = key.rsplit("/", 1)[-1]
        try:
            if self.config is None or agent not in self.agents:
                raise ProtocolError("unknown agent")
            msg = decode(payload, "action", self.keys.run_id)
            if field(msg, "agent", str) != agent:
                raise ProtocolError("agent differs from its key")
            if field(msg, "tick", int) != self.tick_no or not self.in_tick:
                raise ProtocolError("stale tick")
            if agent in self.replies:
                raise ProtocolError("duplicate")
            if any(msg.get(name) != sent for name, sent in self.sent.items()):
                raise ProtocolError("entries do not match the tick")
            n = len(self.in_tick)
            actions = column(msg, "action", ACTION, n)
            entries = column(msg, "entries", COUNT, n)
            acting = actions[self.running]
            if (
                (actions[~self.running] != NO_ACTION).any()
                or (acting < 0).any()
                or (acting >= self.action_range[agent]).any()
            ):
                raise ProtocolError("action out of range")
        except ProtocolError as exc:
            self.rejections.add(key, exc.reason)
            return
        self.replies[agent] = (acting, entries)
        if len(self.replies) == len(self.agents):
            self._advance()

    def _advance(self) -> None:
        running = [env for env, r in zip(self.in_tick, self.running.tolist()) if r]
        if running:
            self._step(running)
        ended = np.flatnonzero(~self.running).tolist()
        if ended:
            entries = np.mean([self.replies[a][1][ended] for a in self.agents], axis=0).tolist()
            results = []
            for i, n in zip(ended, entries):
                env = self.in_tick[i]
                results.append([env.trial, env.episode, env.step, env.ret, env.discounted, n])
                del self.active[env.trial]
            self.bus.publish(self.keys.result, encode("result", self.keys.run_id, trials=results))
        self._publish_tick()

    def _step(self, running: list[TrialEnvironment]) -> None:
        """Apply the agents' actions to the running trials of the tick."""
        n = len(running)
        joint = np.full((n, self.config.spec.miners), NO_ACTION, dtype=np.int64)  # -1: does not move
        for role in self.roles:
            actions = self.replies[role.id][0].astype(np.int64)
            miner, move = role.moves(actions)
            joint[np.arange(n), miner] = move
        if self.publish_joint:
            self.bus.publish(
                self.keys.joint,
                encode(
                    "joint",
                    self.keys.run_id,
                    tick=self.tick_no,
                    trial=np.array([env.trial for env in running], dtype=INT).tobytes(),
                    episode=np.array([env.episode for env in running], dtype=INT).tobytes(),
                    step=np.array([env.step for env in running], dtype=INT).tobytes(),
                    joint=joint.astype(ACTION).tobytes(),
                ),
            )
        rows = np.array([env.slot for env in running])
        rewards, _ = self.domain.step_batch(self.batch, rows, joint)
        terminal = self.domain.terminal(self.batch, rows)
        for env, reward, end in zip(running, rewards.tolist(), terminal.tolist()):
            env.record(reward, end)

    def tick(self, now: float) -> None:
        super().tick(now)
        if self.in_tick and now > self.deadline:
            missing = [a for a in self.agents if a not in self.replies]
            raise RunError(
                f"env-server: no action from {', '.join(missing)} for tick {self.tick_no} "
                f"within {self.timeout:g} s"
            )
