"""The environment server: owns the concrete states and steps them in lockstep.

One tick: publish every in-flight trial's objects, last reward and done flag on
``state``; wait until each agent node has answered on its own ``action/<id>`` key;
apply the joint actions. A trial whose episode ended is sent once more with its done
flag so the agents learn from the last transition; their answer carries their
Q-table sizes, and the episode's result goes to the orchestrator. While episodes run,
a result message with no entries goes out every ``HEARTBEAT`` seconds, so an episode
longer than the orchestrator's timeout (uncapped learning on a large map) is told
apart from a server that has stopped stepping.
"""

from __future__ import annotations

import time
from pathlib import Path

from moomdp.bus import Bus
from moomdp.component import Participant, RunError
from moomdp.config import RunConfig
from moomdp.episode import TrialEnvironment
from moomdp.goldmine import Goldmine
from moomdp.protocol import NO_ACTION, RUNNING, ProtocolError, decode, encode, field, int_row

HEARTBEAT = 1.0
"""Seconds between the empty result messages that show the server is stepping."""


class EnvServer(Participant):
    """Hosts the environments of every trial in flight."""

    role = ident = "env-server"

    def __init__(self, bus: Bus, run_id: str, timeout: float = 30.0, state_dir: Path | None = None) -> None:
        super().__init__(bus, run_id, timeout, state_dir)
        self.active: dict[int, TrialEnvironment] = {}  # an episode in flight or ending
        self.tick_no = 0
        self.in_tick: list[TrialEnvironment] = []
        self.replies: dict[str, dict[int, tuple[int, int]]] = {}
        self.deadline = 0.0
        self.heartbeat = 0.0
        bus.subscribe(self.keys.episodes, self._on_episodes)
        bus.subscribe(self.keys.actions, self._on_action)

    def configure(self, config: RunConfig) -> None:
        self.domain = Goldmine(config.spec)
        self.roles = config.roles
        self.agents = config.agent_ids
        self.action_range = {r.id: r.n_actions for r in config.roles}
        self.publish_joint = any(r.observes_joint for r in config.roles)

    def new_trial(self, trial: int) -> TrialEnvironment:
        return TrialEnvironment(self.domain, self.config.seed, trial)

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
        self.in_tick = list(self.active.values())
        if not self.in_tick:
            return
        self.tick_no += 1
        self.replies = {}
        self.deadline = time.monotonic() + self.timeout
        entries = [
            [
                env.trial,
                env.episode,
                env.step,
                env.evaluation,
                env.reward,
                env.done,
                {name: [[i, *o] for i, o in enumerate(objs)] for name, objs in env.state.items()},
            ]
            for env in self.in_tick
        ]
        self.bus.publish(
            self.keys.state, encode("state", self.keys.run_id, tick=self.tick_no, trials=entries)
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
            rows = [int_row(r, 5, "action entry") for r in field(msg, "trials", tuple)]
            if [r[:3] for r in rows] != [(e.trial, e.episode, e.step) for e in self.in_tick]:
                raise ProtocolError("entries do not match the tick")
            for env, (_, _, _, action, _) in zip(self.in_tick, rows):
                expected_none = env.done != RUNNING
                if (action == NO_ACTION) != expected_none or not -1 <= action < self.action_range[agent]:
                    raise ProtocolError("action out of range")
        except ProtocolError as exc:
            self.rejections.add(key, exc.reason)
            return
        self.replies[agent] = {r[0]: (r[3], r[4]) for r in rows}
        if len(self.replies) == len(self.agents):
            self._advance()

    def _advance(self) -> None:
        results, joints = [], []
        for env in self.in_tick:
            answers = [self.replies[a][env.trial] for a in self.agents]
            if env.done == RUNNING:
                joint: list[int | None] = [None] * self.config.spec.miners  # None: does not move
                for role, (action, _) in zip(self.roles, answers):
                    miner, move = role.moves(action)
                    joint[miner] = move
                joints.append([env.trial, env.episode, env.step, joint])
                env.act(joint)
            else:
                entries = sum(n for _, n in answers) / len(answers)
                results.append([env.trial, env.episode, env.step, env.ret, env.discounted, entries])
                del self.active[env.trial]
        if self.publish_joint and joints:
            self.bus.publish(
                self.keys.joint, encode("joint", self.keys.run_id, tick=self.tick_no, trials=joints)
            )
        if results:
            self.bus.publish(self.keys.result, encode("result", self.keys.run_id, trials=results))
        self._publish_tick()

    def tick(self, now: float) -> None:
        super().tick(now)
        if self.in_tick and now - self.heartbeat >= HEARTBEAT:
            self.heartbeat = now
            self.bus.publish(self.keys.result, encode("result", self.keys.run_id, trials=[]))
        if self.in_tick and now > self.deadline:
            missing = [a for a in self.agents if a not in self.replies]
            raise RunError(
                f"env-server: no action from {', '.join(missing)} for tick {self.tick_no} "
                f"within {self.timeout:g} s"
            )
