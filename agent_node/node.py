"""An agent node: one agent's learners (one per trial), fed by ``state``.

It subscribes to ``config``, ``control`` and ``state``, never to ``action/**``: nothing
it receives carries another agent's action. A MAQL node, which must observe the joint
action, also subscribes to ``joint``; no other node does.
"""

from __future__ import annotations

from pathlib import Path

from moomdp.agent import LearningAgent
from moomdp.bus import Bus
from moomdp.component import Participant, RunError
from moomdp.config import RunConfig
from moomdp.protocol import ProtocolError, decode, encode, field, int_row


class AgentNode(Participant):
    """Agent ``agent_id`` (``miner-<i>``, or ``saql``) of run ``run_id``."""

    role = "agent"

    def __init__(
        self, bus: Bus, run_id: str, agent_id: str, timeout: float = 30.0, state_dir: Path | None = None
    ) -> None:
        self.ident = agent_id
        super().__init__(bus, run_id, timeout, state_dir)
        self.last_tick = 0
        self.joints: dict[int, tuple[int, int, tuple[int, ...]]] = {}  # trial -> (episode, step, u)
        self.deferred: tuple[str, bytes] | None = None  # a state that came before its joint
        self.action_key = self.keys.action(agent_id)
        bus.subscribe(self.keys.state, self._on_state)

    def configure(self, config: RunConfig) -> None:
        if self.ident not in config.agent_ids:
            raise RunError(
                f"agent id {self.ident} is not in run {config.run_id} "
                f"(its agents are {', '.join(config.agent_ids)})"
            )
        self.codec = LearningAgent.codec(config)
        self.observes_joint = config.roles[config.agent_ids.index(self.ident)].observes_joint
        if self.observes_joint:
            self.bus.subscribe(self.keys.joint, self._on_joint)

    def new_trial(self, trial: int) -> LearningAgent:
        return LearningAgent(self.config, self.ident, trial, self.codec)

    def rewind(self, tick_base: int) -> None:
        self.last_tick, self.joints, self.deferred = tick_base, {}, None

    def _on_state(self, key: str, payload: bytes) -> None:
        config = self.config
        if config is None:
            self.rejections.add(key, "state before the configuration")
            return
        try:
            msg = decode(payload, "state", self.keys.run_id)
            tick = field(msg, "tick", int)
            if tick <= self.last_tick:
                raise ProtocolError("stale tick")
            entries = [self._parse(e, config) for e in field(msg, "trials", tuple)]
            if len({e[0] for e in entries}) != len(entries):
                raise ProtocolError("duplicate trial")
        except ProtocolError as exc:
            self.rejections.add(key, exc.reason)
            return
        joints = self.joints
        if self.observes_joint and any(joints.get(e[0], ())[:2] != (e[1], e[2] - 1) for e in entries if e[2]):
            self.deferred = (key, payload)  # u_{k-1} is still on its way
            return
        self.last_tick = tick
        actions, sizes = [], []
        for trial, episode, step, evaluation, reward, done, state in entries:
            agent = self.trials[trial]
            joint = joints[trial][2] if self.observes_joint and step else None
            actions.append(agent.observe(episode, step, evaluation, reward, done, state, joint))
            sizes.append(agent.learner.entries)
        self.bus.publish(
            self.action_key,
            encode(
                "action", self.keys.run_id, agent=self.ident, tick=tick, actions=bytes(actions), entries=sizes
            ),
        )

    def _on_joint(self, key: str, payload: bytes) -> None:
        spec = self.config.spec
        try:
            msg = decode(payload, "joint", self.keys.run_id)
            entries = [int_row(e[:3], 3, "joint entry") + (e[3],) for e in field(msg, "trials", tuple)]
            for _, _, _, joint in entries:
                if len(int_row(joint, spec.miners, "joint action")) and not all(
                    0 <= a < spec.n_actions for a in joint
                ):
                    raise ProtocolError("joint action out of range")
        except (ProtocolError, TypeError, IndexError):
            self.rejections.add(key, "bad joint message")
            return
        for trial, episode, step, joint in entries:
            self.joints[trial] = (episode, step, joint)
        if self.deferred is not None:
            state_key, state_payload = self.deferred
            self.deferred = None
            self._on_state(state_key, state_payload)

    def _parse(self, entry: object, config: RunConfig) -> tuple:
        """Validate one state entry; return it with the objects as checked codes."""
        if not isinstance(entry, tuple) or len(entry) != 7:
            raise ProtocolError("bad state entry")
        trial, episode, step, evaluation, reward, done, objects = entry
        if not (
            type(trial) is int
            and type(episode) is int
            and type(step) is int
            and isinstance(evaluation, bool)
            and isinstance(reward, float)
            and done in (0, 1, 2)
        ):
            raise ProtocolError("bad state entry")
        if trial not in config.trial_numbers or trial in self.released:
            raise ProtocolError("unknown or finished trial")
        agent = self.trials.get(trial)
        if agent is None:
            agent = self.trials[trial] = self.new_trial(trial)
        if not agent.expects(episode, step):
            raise ProtocolError("step out of sequence")
        return trial, episode, step, evaluation, reward, done, self.codec.decode(objects)
