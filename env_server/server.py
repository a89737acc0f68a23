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
from moomdp.codec import StateCodec
from moomdp.component import Participant, RunError
from moomdp.config import RunConfig
from moomdp.episode import TrialEnvironment
from moomdp.goldmine import Goldmine
from moomdp.goldmine_codes import CodedGoldmine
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
        self.replies: dict[str, tuple[bytes, tuple[int, ...]]] = {}  # agent -> (actions, entries)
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
        self.codec = StateCodec.of(self.domain)
        self.dynamics = CodedGoldmine(self.domain, self.codec)

    def new_trial(self, trial: int) -> TrialEnvironment:
        return TrialEnvironment(self.domain, self.codec, self.dynamics, self.config.seed, trial)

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
        objects = self.codec.wire
        entries = [
            [env.trial, env.episode, env.step, env.evaluation, env.reward, env.done, objects(env.state)]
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
            actions, entries = field(msg, "actions", bytes), field(msg, "entries", tuple)
            if len(actions) != len(self.in_tick) or len(entries) != len(self.in_tick):
                raise ProtocolError("entries do not match the tick")
            limit = self.action_range[agent]
            for env, action, size in zip(self.in_tick, actions, entries):
                if env.done == RUNNING:
                    if action >= limit:
                        raise ProtocolError("action out of range")
                elif action != NO_ACTION or type(size) is not int:
                    raise ProtocolError("action for an episode that is over")
        except ProtocolError as exc:
            self.rejections.add(key, exc.reason)
            return
        self.replies[agent] = (actions, entries)
        if len(self.replies) == len(self.agents):
            self._advance()

    def _advance(self) -> None:
        results, joints = [], []
        replies = [self.replies[a] for a in self.agents]
        for i, env in enumerate(self.in_tick):
            if env.done == RUNNING:
                joint: list[int | None] = [None] * self.config.spec.miners  # None: does not move
                for role, (actions, _) in zip(self.roles, replies):
                    miner, move = role.moves(actions[i])
                    joint[miner] = move
                if self.publish_joint:
                    joints.append([env.trial, env.episode, env.step, joint])
                env.act(joint)
            else:
                entries = sum(sizes[i] for _, sizes in replies) / len(replies)
                results.append([env.trial, env.episode, env.step, env.ret, env.discounted, entries])
                del self.active[env.trial]
        if joints:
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
