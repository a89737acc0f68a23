"""What every process of a run is: a reactive component driven by one event loop."""

from __future__ import annotations

import hashlib
import logging
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import msgpack

from moomdp.core.config import ConfigError, RunConfig
from moomdp.core.protocol import Keys, ProtocolError, Rejections, decode, encode, field
from moomdp.runtime.bus import Bus, Token
from moomdp.runtime.checkpoint import CheckpointError, read_part, write_part


class RunError(RuntimeError):
    """A condition that ends the run (a missing or dead peer, a timeout, a conflict);
    the message names what was waited for or what went wrong."""


class Component:
    """Handlers for subscriptions plus a timer; ``finished`` ends its loop."""

    role: str = ""
    ident: str = ""
    finished: bool = False

    def tick(self, now: float) -> None:
        """Check deadlines; called a few times per second by :func:`serve`."""


def config_digest(config: RunConfig) -> str:
    """Short fingerprint of a configuration, echoed by components that adopted it."""
    return hashlib.sha256(msgpack.packb(config.to_dict())).hexdigest()[:16]


def claim(bus: Bus, key: str, ident: str, run_id: str) -> Token:
    """Declare this component's liveliness token, unless one with its id is alive.

    Raises:
        RunError: another process already runs as ``ident`` in this run.
    """
    if bus.live_tokens(key, timeout=1.0):
        raise RunError(f"another {ident} is already running in run {run_id}")
    return bus.declare_token(key)


def serve(bus: Bus, components: Sequence[Component], poll: float = 0.05) -> None:
    """Run ``components`` on ``bus`` until all have finished.

    Raises:
        RunError: from a component, ending the run.
    """
    last_tick = 0.0
    while not all(c.finished for c in components):
        bus.dispatch(poll)
        now = time.monotonic()
        if now - last_tick >= poll:
            last_tick = now
            for component in components:
                component.tick(now)


class Participant(Component):
    """A component configured by the orchestrator: the env server or an agent node.

    It announces itself with a liveliness token, adopts the first run configuration
    it receives and acknowledges it on ``ready`` (again on every republication, in
    case the orchestrator missed it), refuses a different one, and ends on the
    orchestrator's stop (one that routes, once the orchestrator has left too), on its
    abort, or when the orchestrator's token disappears (with checkpoints on, only if
    it is not back within the timeout). On the
    orchestrator's ``checkpoint`` it writes its state to ``state_dir`` and acknowledges
    with the file's checksum; on ``restore`` it rolls back to such a file.
    """

    def __init__(self, bus: Bus, run_id: str, timeout: float, state_dir: Path | None = None) -> None:
        self.bus = bus
        self.state_dir = (state_dir or Path("moomdp-state")) / run_id / self.ident
        self.orchestrator_gone = 0.0  # when its token disappeared, while we wait for it
        self.stopped = 0.0  # when told to stop, by a component that routes and so stays
        self.keys = Keys(run_id)
        self.timeout = timeout
        self.log = logging.getLogger(f"moomdp.{self.ident}")
        self.rejections = Rejections(self.log)
        self.config: RunConfig | None = None
        self.trials: dict[int, Any] = {}  # per-trial state, each with snapshot() / restore()
        self.released: set[int] = set()  # finished trials, never to come back
        self.checkpoint = -1  # the last checkpoint written or rolled back to
        self._born = time.monotonic()
        bus.subscribe(self.keys.config, self._on_config)
        bus.subscribe(self.keys.control, self._on_control)
        # the orchestrator's own token only: another under alive/orchestrator/ is not it leaving
        bus.watch_tokens(self.keys.alive("orchestrator", "orchestrator"), self._on_orchestrator)
        self.token = claim(bus, self.keys.alive(self.role, self.ident), self.ident, run_id)

    def configure(self, config: RunConfig) -> None:
        """Set up for ``config``; raise RunError if this component cannot take part."""

    def new_trial(self, trial: int) -> Any:
        """Fresh state for ``trial`` (its environment, or this agent's learner)."""
        raise NotImplementedError

    def rewind(self, tick_base: int) -> None:
        """Drop what was in flight when rolling back; steps from now on are numbered
        above ``tick_base``, so messages from before the rollback count as stale."""

    def release(self, trials: Sequence[int]) -> None:
        """Forget the state of finished ``trials``."""
        for trial in trials:
            self.trials.pop(trial, None)
            self.released.add(trial)

    def snapshot(self) -> dict:
        """This component's whole state, taken between episodes."""
        return {"trials": {t: x.snapshot() for t, x in self.trials.items()}, "released": set(self.released)}

    def restore(self, state: dict, tick_base: int) -> None:
        """Roll back to a :meth:`snapshot`."""
        self.trials = {}
        for trial, snap in state["trials"].items():
            self.trials[trial] = self.new_trial(trial)
            self.trials[trial].restore(snap)
        self.released = set(state["released"])
        self.rewind(tick_base)

    def _checkpoint(self, msg: dict) -> None:
        number = field(msg, "checkpoint", int)
        if not self.checkpoint <= number <= self.checkpoint + 1:
            # the orchestrator numbers them one by one: any other number is not its, and
            # must not make this component delete the parts of committed checkpoints
            raise ProtocolError("a checkpoint that does not follow the last one")
        sha = write_part(self.state_dir / f"part-{number:06d}.pkl", self.snapshot())
        self.checkpoint = number
        self._ack("checkpoint", number, sha=sha)
        for old in self.state_dir.glob("part-*.pkl"):
            # the orchestrator keeps the newest two committed checkpoints, and this one
            # may not be committed yet
            if int(old.stem.split("-")[1]) < number - 2:
                old.unlink(missing_ok=True)

    def _restore(self, msg: dict) -> None:
        number, tick_base = field(msg, "checkpoint", int), field(msg, "tick_base", int)
        sha = field(msg, "parts", dict).get(self.ident)
        try:
            if not isinstance(sha, str):
                raise CheckpointError(f"checkpoint {number} has no part for {self.ident}")
            self.restore(read_part(self.state_dir / f"part-{number:06d}.pkl", sha), tick_base)
        except CheckpointError as exc:
            self.log.error("%s", exc)
            self._ack("restore", number, error=str(exc))
            return
        self.checkpoint = number
        self.log.warning("rolled back to checkpoint %d", number)
        self._ack("restore", number)

    def _ack(self, op: str, number: int, **fields: Any) -> None:
        ack = encode("ack", self.keys.run_id, id=self.ident, op=op, checkpoint=number, **fields)
        self.bus.publish(self.keys.ack(self.ident), ack)

    def _on_config(self, key: str, payload: bytes) -> None:
        try:
            msg = decode(payload, "config", self.keys.run_id)
            config = RunConfig.from_dict(msg.get("config"))
        except (ProtocolError, ConfigError) as exc:
            self.rejections.add(key, str(exc))
            return
        if self.config is None:
            self.configure(config)
            self.config = config
            self.log.info("configured: %s", config)
        elif config != self.config:
            self.rejections.add(key, "a different configuration than the one adopted")
            return
        self.bus.publish(
            self.keys.ready(self.ident),
            encode("ready", self.keys.run_id, role=self.role, id=self.ident, config=config_digest(config)),
        )

    def _on_control(self, key: str, payload: bytes) -> None:
        try:
            msg = decode(payload, "control", self.keys.run_id)
            cmd = field(msg, "cmd", str)
        except ProtocolError as exc:
            self.rejections.add(key, exc.reason)
            return
        if cmd == "stop":
            if self.stopped:
                return
            # the orchestrator stops a run once every trial is released
            if self.config and any(t not in self.released for t in self.config.trial_numbers):
                self.rejections.add(key, "a stop while trials are still due")
                return
            # The router stays until the orchestrator, which leaves last, has gone: the
            # stop may still be on its way to the others through it.
            self.finished, self.stopped = not self.bus.routes, time.monotonic()
            dropped = self.bus.dropped
            report = encode(
                "report", self.keys.run_id, id=self.ident, rejected=self.rejections.summary(), dropped=dropped
            )
            self.bus.publish(self.keys.report(self.ident), report)
            self.token.undeclare()  # tells the orchestrator it may leave too
        elif cmd == "abort":
            raise RunError(f"the orchestrator aborted the run: {msg.get('reason')}")
        elif cmd in ("checkpoint", "restore") and self.config is not None:
            try:
                (self._checkpoint if cmd == "checkpoint" else self._restore)(msg)
            except ProtocolError as exc:
                self.rejections.add(key, exc.reason)
        elif cmd == "release":
            trials = msg.get("trials")
            if isinstance(trials, tuple) and all(type(t) is int for t in trials):
                self.release(trials)
            else:
                self.rejections.add(key, "bad field trials")
        else:
            self.rejections.add(key, "unknown command")

    def _on_orchestrator(self, key: str, alive: bool) -> None:
        if alive:
            self.orchestrator_gone = 0.0
        elif self.stopped:
            self.finished = True
        elif not self.finished:
            if not (self.config and self.config.checkpoint_every):
                raise RunError("the orchestrator left the run before it ended")
            self.orchestrator_gone = time.monotonic()
            self.log.warning("the orchestrator left; waiting %g s for it to resume the run", self.timeout)

    def tick(self, now: float) -> None:
        if self.stopped and now - self.stopped > self.timeout:
            self.finished = True  # the orchestrator has had its time to leave
        if self.orchestrator_gone and now - self.orchestrator_gone > self.timeout:
            raise RunError(f"the orchestrator left the run and was not back within {self.timeout:g} s")
        if self.config is None and now - self._born > self.timeout:
            raise RunError(
                f"{self.ident}: no run configuration on {self.keys.config} after "
                f"{self.timeout:g} s; is an orchestrator running with --run-id {self.keys.run_id}?"
            )
