"""What every process of a run is: a reactive component driven by one event loop."""

from __future__ import annotations

import hashlib
import logging
import time
from collections.abc import Sequence

import msgpack

from moomdp.bus import Bus, Token
from moomdp.config import ConfigError, RunConfig
from moomdp.protocol import Keys, ProtocolError, Rejections, decode, encode, field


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
    orchestrator's stop, on its abort, or when the orchestrator's token disappears.
    """

    def __init__(self, bus: Bus, run_id: str, timeout: float) -> None:
        self.bus = bus
        self.keys = Keys(run_id)
        self.timeout = timeout
        self.log = logging.getLogger(f"moomdp.{self.ident}")
        self.rejections = Rejections(self.log)
        self.config: RunConfig | None = None
        self._born = time.monotonic()
        bus.subscribe(self.keys.config, self._on_config)
        bus.subscribe(self.keys.control, self._on_control)
        bus.watch_tokens(self.keys.alive("orchestrator", "*"), self._on_orchestrator)
        self.token = claim(bus, self.keys.alive(self.role, self.ident), self.ident, run_id)

    def configure(self, config: RunConfig) -> None:
        """Set up for ``config``; raise RunError if this component cannot take part."""

    def release(self, trials: Sequence[int]) -> None:
        """Forget the state of finished ``trials``."""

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
            self.keys.ready,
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
            self.finished = True
            dropped = getattr(self.bus, "dropped", 0)
            report = encode(
                "report", self.keys.run_id, id=self.ident, rejected=self.rejections.summary(), dropped=dropped
            )
            self.bus.publish(self.keys.report, report)
            self.token.undeclare()  # tells the orchestrator it may leave too
        elif cmd == "abort":
            raise RunError(f"the orchestrator aborted the run: {msg.get('reason')}")
        elif cmd == "release":
            trials = msg.get("trials")
            if isinstance(trials, tuple) and all(type(t) is int for t in trials):
                self.release(trials)
            else:
                self.rejections.add(key, "bad field trials")
        else:
            self.rejections.add(key, "unknown command")

    def _on_orchestrator(self, key: str, alive: bool) -> None:
        if not alive and not self.finished:
            raise RunError("the orchestrator left the run before it ended")

    def tick(self, now: float) -> None:
        if self.config is None and now - self._born > self.timeout:
            raise RunError(
                f"{self.ident}: no run configuration on {self.keys.config} after "
                f"{self.timeout:g} s; is an orchestrator running with --run-id {self.keys.run_id}?"
            )
