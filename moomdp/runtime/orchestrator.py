"""The orchestrator: the run's single source of configuration and its sequencer.

It announces the configuration on ``config`` (again whenever a component appears, so
late joiners and watchers get it), waits until the env server and every agent node
acknowledge it, then feeds the env server one episode command per trial at a time on
``episodes``, collects the results, and ends the run with ``control: stop``.

With checkpoints on, every ``checkpoint_every`` episodes it holds back new episode
commands until the episodes in flight are over (a barrier), asks every component to
write its state, and commits the checkpoint (a manifest of the parts' checksums plus
its own state) once all have. When a component disappears it pauses; once the
component is back, every component rolls back to the last committed checkpoint and
the run goes on, with exactly the results it would have had: a trial's numbers depend
only on its own episode sequence, never on when an episode runs.
"""

from __future__ import annotations

import logging
import time
from collections import Counter
from dataclasses import astuple
from pathlib import Path
from typing import Any

import msgpack

from moomdp.core.config import RunConfig
from moomdp.core.protocol import Keys, ProtocolError, Rejections, decode, encode, field, int_row, sender
from moomdp.core.results import Evaluations, Row, run_summary
from moomdp.core.schedule import trial_schedule
from moomdp.runtime.bus import Bus
from moomdp.runtime.checkpoint import read_manifests, write_manifest
from moomdp.runtime.component import Component, RunError, claim, config_digest

REANNOUNCE = 0.5
REPORT_GRACE = 2.0
DEPARTURE_GRACE = 0.5
"""Seconds from the first departure from a run that cannot recover until the
orchestrator ends it: when the router goes (an env server that routes the run),
everyone's token goes with it, one delivery each, and the error names them all."""


class Orchestrator(Component):
    """Runs ``config`` to the end and returns its rows in :attr:`rows`."""

    role = ident = "orchestrator"

    def __init__(
        self,
        bus: Bus,
        config: RunConfig,
        timeout: float = 60.0,
        progress: Any = None,
        checkpoint_dir: Path | None = None,
        resume: bool = False,
    ) -> None:
        self.bus = bus
        self.config = config
        self.timeout = timeout
        self.progress = progress
        self.keys = Keys(config.run_id)
        self.log = logging.getLogger("moomdp.orchestrator")
        self.rejections = Rejections(self.log)
        self.schedule = trial_schedule(config)
        self.expected = {"env-server": "env-server", **{a: "agent" for a in config.agent_ids}}
        self.digest = config_digest(config)
        self.ready: set[str] = set()
        self.refused: dict[str, str] = {}  # components that answered, but cannot take part
        self.present: set[str] = set()
        self.running = False
        self.stopping = 0.0  # when the stop (or abort) was first sent
        self.awaiting_reports = False  # after a stop: each component's report comes last
        self.all_left = 0.0  # when the last component left
        self.left: list[str] = []  # who left a run that cannot recover
        self.first_left = 0.0  # when the first of them did
        self.pending = list(config.trial_numbers)  # trials not started, in order
        self.next_episode: dict[int, int] = {}  # trials in flight -> episode awaited
        # trials in flight -> the last episode commanded: one ahead of the one awaited, so
        # the env server starts it the moment the other ends, without a round trip here
        self.last_sent: dict[int, int] = {}
        self.started_at: dict[int, float] = {}
        self.wall_time: dict[int, float] = {}
        self.evaluations = Evaluations(config)
        self.reports: dict[str, dict] = {}
        self.env_steps = 0
        self.trial_steps: Counter[int] = Counter()  # a run lasts as long as its longest trial
        self.episodes_done = 0
        self.run_time = (0.0, 0.0)  # start and end of the running phase
        self.announced = 0.0
        self.last_news = time.monotonic()
        self._config_msg = encode("config", config.run_id, config=config.to_dict())
        # checkpoints and recovery
        self.checkpoint_dir = checkpoint_dir or Path("moomdp-out") / "checkpoints"
        self.phase = "run"  # or barrier, acks (parts being written), recover, restore
        self.phase_since = 0.0
        self.held: list[list[int]] = []  # episode commands kept back by a barrier or recovery
        self.outstanding: Counter[int] = Counter()  # per trial, episodes out and not reported
        self.checkpoints: list[tuple[int, dict]] = []  # committed, oldest first
        self.next_checkpoint = config.checkpoint_every
        self.acks: dict[str, str] = {}  # component -> its part's checksum, or "ok" once restored
        self.snapshot_taken: tuple[int, dict] = (-1, {})  # the checkpoint being written, own state
        self.resume = resume
        if resume:
            self.checkpoints, skipped = read_manifests(self.checkpoint_dir)
            for note in skipped:
                self.log.warning("%s", note)
            if self.checkpoints[-1][1]["config"] != config.to_dict():
                raise RunError(f"the checkpoints in {self.checkpoint_dir} belong to another configuration")
        bus.subscribe(self.keys.ack("*"), self._on_ack)
        bus.subscribe(self.keys.ready("*"), self._on_ready)
        bus.subscribe(self.keys.report("*"), self._on_report)
        bus.subscribe(self.keys.result, self._on_result)
        bus.watch_tokens(self.keys.alive_all, self._on_token)
        claim(bus, self.keys.alive(self.role, self.ident), self.ident, config.run_id)

    def _announce(self) -> None:
        self.announced = time.monotonic()
        self.bus.publish(self.keys.config, self._config_msg)

    def _on_token(self, key: str, alive: bool) -> None:
        role, ident = key.split("/")[-2:]
        if self.expected.get(ident) == role:
            (self.present.add if alive else self.present.discard)(ident)
        if alive:
            self._announce()
        elif self.stopping:
            self._check_done()
        elif self.running and self.expected.get(ident) == role:
            if not self.config.checkpoint_every:
                self.left.append(f"{ident} ({role})")
                self.first_left = self.first_left or time.monotonic()
                return
            self.log.warning("%s left; pausing until it is back, then rolling back", ident)
            self.ready.discard(ident)
            self._enter("recover")

    def _on_report(self, key: str, payload: bytes) -> None:
        """A component's last word: the messages it rejected or dropped."""
        try:
            msg = decode(payload, "report", self.keys.run_id)
            ident, rejected = sender(key, msg), field(msg, "rejected", dict)
            if ident not in self.expected or not all(type(n) is int for n in rejected.values()):
                raise ProtocolError("bad report")
            if not self.awaiting_reports or ident in self.reports:
                raise ProtocolError("a report before the stop, or a second one")
        except ProtocolError as exc:
            self.rejections.add(key, exc.reason)
            return
        self.reports[ident] = {"rejected": dict(rejected), "dropped": msg.get("dropped", 0)}
        if self.stopping:
            self._check_done()

    def _on_ready(self, key: str, payload: bytes) -> None:
        try:
            msg = decode(payload, "ready", self.keys.run_id)
            ident, role = sender(key, msg), field(msg, "role", str)
            if self.expected.get(ident) != role:
                raise ProtocolError("not a component of this run")
            if field(msg, "config", str) != self.digest:
                self.refused[ident] = "it runs another configuration"
                raise ProtocolError("runs another configuration")
        except ProtocolError as exc:
            if exc.reason == "schema version" and isinstance(msg := _envelope(payload), dict):
                self.refused[str(msg.get("id"))] = f"it speaks schema version {msg.get('v')}"
            self.rejections.add(key, exc.reason)
            return
        self.ready.add(ident)
        everyone = self.ready == set(self.expected) and self.present >= set(self.expected)
        if not self.running and self.ready == set(self.expected):
            self._start()
        elif self.phase == "recover" and everyone:
            self._restore()

    def _start(self) -> None:
        self.running = True
        self.last_news = time.monotonic()
        self.run_time = (self.last_news, self.last_news)
        self.log.info("all %d components ready; starting", len(self.expected))
        if self.resume:
            self._restore()
            return
        if self.config.checkpoint_every:
            self._enter("barrier")  # checkpoint 0, the start, before any episode
        commands = [c for _ in range(self.config.batch) for c in self._begin(self.pending.pop(0))]
        self._send(commands)
        self._maybe_checkpoint()

    def _enter(self, phase: str) -> None:
        self.phase, self.phase_since = phase, time.monotonic()
        if phase in ("recover", "restore"):
            self.acks = {}

    def _begin(self, trial: int) -> list[list[int]]:
        """The commands of a trial's first episodes: the first, and the one after it."""
        self.next_episode[trial] = 0
        self.last_sent[trial] = min(1, len(self.schedule) - 1)
        self.started_at[trial] = time.monotonic()
        return [self._command(trial, e) for e in range(self.last_sent[trial] + 1)]

    def _command(self, trial: int, episode: int) -> list[int]:
        e = self.schedule[episode]
        return [trial, episode, int(e.evaluation), e.cap]

    def _send(self, commands: list[list[int]]) -> None:
        if self.phase != "run":
            self.held += commands
        elif commands:
            self.outstanding.update(c[0] for c in commands)
            self.bus.publish(self.keys.episodes, encode("episodes", self.keys.run_id, trials=commands))

    def _maybe_checkpoint(self) -> None:
        """Take the checkpoint a barrier waits for once no episode is in flight."""
        if self.phase != "barrier" or self.outstanding:
            return
        self._enter("acks")
        number = self.checkpoints[-1][0] + 1 if self.checkpoints else 0
        self.acks = {}
        self.snapshot_taken = (number, self._own_state())
        self.bus.publish(
            self.keys.control, encode("control", self.keys.run_id, cmd="checkpoint", checkpoint=number)
        )

    def _own_state(self) -> dict:
        now = time.monotonic()
        return {
            "pending": list(self.pending),
            "next_episode": {str(t): e for t, e in self.next_episode.items()},
            "last_sent": {str(t): e for t, e in self.last_sent.items()},
            "held": [list(c) for c in self.held],
            "elapsed": {str(t): now - s for t, s in self.started_at.items()},
            "wall_time": {str(t): s for t, s in self.wall_time.items()},
            "rows": [list(astuple(r)) for r in self.rows],
            "evaluating": {str(t): list(v) for t, v in self.evaluations.open.items()},
            "env_steps": self.env_steps,
            "trial_steps": {str(t): n for t, n in self.trial_steps.items()},
            "episodes_done": self.episodes_done,
            "next_checkpoint": self.next_checkpoint,
        }

    def _adopt(self, state: dict) -> None:
        now = time.monotonic()
        self.pending = list(state["pending"])
        self.next_episode = {int(t): e for t, e in state["next_episode"].items()}
        self.last_sent = {int(t): e for t, e in state["last_sent"].items()}
        self.held = [list(c) for c in state["held"]]
        self.started_at = {int(t): now - s for t, s in state["elapsed"].items()}
        self.wall_time = {int(t): s for t, s in state["wall_time"].items()}
        self.evaluations.rows = [Row(*r) for r in state["rows"]]
        self.evaluations.open = {int(t): tuple(v) for t, v in state["evaluating"].items()}
        self.env_steps, self.episodes_done = state["env_steps"], state["episodes_done"]
        self.trial_steps = Counter({int(t): n for t, n in state.get("trial_steps", {}).items()})
        self.next_checkpoint = state["next_checkpoint"]
        self.outstanding = Counter()
        if self.progress is not None:
            self.progress.n = self.episodes_done
            self.progress.refresh()

    def _restore(self) -> None:
        """Roll every component back to the newest committed checkpoint."""
        if not self.checkpoints:
            raise RunError("a component was lost before the first checkpoint was committed")
        number, manifest = self.checkpoints[-1]
        self._enter("restore")
        msg = encode(
            "control",
            self.keys.run_id,
            cmd="restore",
            checkpoint=number,
            parts=manifest["parts"],
            tick_base=time.time_ns(),
        )
        self.bus.publish(self.keys.control, msg)

    def _on_ack(self, key: str, payload: bytes) -> None:
        try:
            msg = decode(payload, "ack", self.keys.run_id)
            ident, op, number = sender(key, msg), field(msg, "op", str), field(msg, "checkpoint", int)
            if ident not in self.expected:
                raise ProtocolError("not a component of this run")
        except ProtocolError as exc:
            self.rejections.add(key, exc.reason)
            return
        if op == "checkpoint" and self.phase == "acks" and number == self.snapshot_taken[0]:
            self.acks[ident] = field(msg, "sha", str)
            if set(self.acks) == set(self.expected):
                self._commit()
        elif (
            op == "restore"
            and self.phase == "restore"
            and self.checkpoints
            and number == self.checkpoints[-1][0]
        ):
            if "error" in msg:
                self.log.warning(
                    "checkpoint %d is unusable (%s); trying the one before", number, msg["error"]
                )
                self.checkpoints.pop()
                self._restore()
                return
            self.acks[ident] = "ok"
            if set(self.acks) == set(self.expected):
                self._adopt(self.checkpoints[-1][1]["orchestrator"])
                self.log.warning("every component is back at checkpoint %d; going on", number)
                self._resume_run()

    def _commit(self) -> None:
        number, state = self.snapshot_taken
        manifest = {"parts": dict(self.acks), "orchestrator": state, "config": self.config.to_dict()}
        write_manifest(self.checkpoint_dir, number, manifest)
        self.checkpoints = [*self.checkpoints[-1:], (number, manifest)]  # the newest two suffice
        self._resume_run()

    def _resume_run(self) -> None:
        self._enter("run")
        self.last_news = time.monotonic()
        commands, self.held = self.held, []
        self._send(commands)

    def _on_result(self, key: str, payload: bytes) -> None:
        if self.phase in ("recover", "restore"):
            return  # from before the rollback: the checkpoint's state supersedes it
        try:
            msg = decode(payload, "result", self.keys.run_id)
            results = []
            for entry in field(msg, "trials", tuple):
                if not isinstance(entry, tuple) or len(entry) != 6:
                    raise ProtocolError("bad result entry")
                trial, episode, steps = int_row(entry[:3], 3, "result entry")
                if not all(isinstance(v, float) for v in entry[3:]):
                    raise ProtocolError("bad result entry")
                if self.next_episode.get(trial) != episode:
                    raise ProtocolError("unexpected episode")
                results.append((trial, episode, steps, *entry[3:]))
        except ProtocolError as exc:
            self.rejections.add(key, exc.reason)
            return
        self.last_news = time.monotonic()
        if not results:
            return  # the env server's heartbeat: it is stepping a long episode
        commands, released = [], []
        for trial, episode, steps, ret, disc, entries in results:
            e = self.schedule[episode]
            self.outstanding[trial] -= 1
            if not self.outstanding[trial]:
                del self.outstanding[trial]
            self.env_steps += steps
            self.trial_steps[trial] += steps
            self.episodes_done += 1
            if e.evaluation:
                self.evaluations.add(trial, e, steps, ret, disc, entries)
            if self.progress is not None:
                self.progress.update(1)
            elapsed = self.last_news - self.started_at[trial]
            over_time = self.config.time_limit and elapsed > self.config.time_limit
            if self.last_sent[trial] + 1 < len(self.schedule) and not over_time:
                self.last_sent[trial] += 1
                commands.append(self._command(trial, self.last_sent[trial]))
            if episode < self.last_sent[trial]:
                self.next_episode[trial] = episode + 1
                continue
            if over_time:
                self.log.warning("trial %d stopped at its time limit after episode %d", trial, episode)
            del self.next_episode[trial], self.last_sent[trial]
            self.evaluations.open.pop(trial, None)  # an evaluation cut short by the time limit
            self.wall_time[trial] = elapsed
            released.append(trial)
            if self.pending:
                commands += self._begin(self.pending.pop(0))
        every = self.config.checkpoint_every
        if every and self.phase == "run" and self.episodes_done >= self.next_checkpoint:
            self.next_checkpoint = (self.episodes_done // every + 1) * every
            self._enter("barrier")
        self._send(commands)
        self._maybe_checkpoint()
        if released:
            self.bus.publish(
                self.keys.control, encode("control", self.keys.run_id, cmd="release", trials=released)
            )
        if not self.next_episode and not self.pending:
            self.stopping = time.monotonic()
            self.rows.sort()
            self.run_time = (self.run_time[0], self.stopping)
            self._stop()

    def _stop(self) -> None:
        """Ask everyone to stop; the orchestrator leaves last, once all have left."""
        self.awaiting_reports = True
        self.bus.publish(self.keys.control, encode("control", self.keys.run_id, cmd="stop"))
        self._check_done()

    def _check_done(self) -> None:
        """Finished once every component has left and, after a stop, sent its report
        (which may come after its token has gone; one that died sends none, so waiting
        for it ends after REPORT_GRACE)."""
        if self.present:
            return
        self.all_left = self.all_left or time.monotonic()
        reported = set(self.reports) >= set(self.expected)
        waited = time.monotonic() - self.all_left > REPORT_GRACE
        self.finished = not self.awaiting_reports or reported or waited

    def tick(self, now: float) -> None:
        if self.left and now - self.first_left >= DEPARTURE_GRACE:
            raise RunError(f"{', '.join(self.left)} left the run before it ended")
        if self.stopping:
            self._check_done()
            if now - self.stopping > self.timeout:
                raise RunError(f"orchestrator: {', '.join(sorted(self.present))} did not stop")
            if now - self.announced > REANNOUNCE:
                self.announced = now
                self._stop()
            return
        if self.running:
            late = now - self.phase_since > self.timeout
            if self.phase == "recover" and late:
                missing = ", ".join(sorted(set(self.expected) - (self.ready & self.present)))
                raise RunError(f"orchestrator: {missing} did not come back within {self.timeout:g} s")
            if self.phase in ("acks", "restore") and late:
                waiting = ", ".join(sorted(set(self.expected) - set(self.acks)))
                raise RunError(f"orchestrator: no {self.phase} acknowledgement from {waiting}")
            if self.phase in ("run", "barrier") and now - self.last_news > self.timeout:
                raise RunError(f"orchestrator: no episode result from env-server for {self.timeout:g} s")
            return
        if now - self.announced > REANNOUNCE:
            self._announce()
        if now - self.last_news > self.timeout:
            missing = sorted(
                f"{i} ({r}{'; ' + self.refused[i] if i in self.refused else ''})"
                for i, r in self.expected.items()
                if i not in self.ready
            )
            raise RunError(
                f"orchestrator: timed out after {self.timeout:g} s waiting for "
                f"{', '.join(missing)} to join run {self.config.run_id}"
            )

    @property
    def rows(self) -> list[Row]:
        """results.csv's rows so far: one per evaluation."""
        return self.evaluations.rows

    def summary(self) -> dict[str, Any]:
        """What the run did and how fast: not part of the deterministic results."""
        seconds = self.run_time[1] - self.run_time[0]
        counts = (self.env_steps, self.episodes_done, self.wall_time, self.trial_steps)
        return run_summary(self.config, seconds, *counts) | {
            "rejected_messages": {"orchestrator": self.rejections.summary()}
            | {ident: r["rejected"] for ident, r in sorted(self.reports.items())},
            "dropped_messages": {ident: r["dropped"] for ident, r in sorted(self.reports.items())},
        }

    def abort(self, reason: str) -> None:
        """Tell every component the run is over because of ``reason``; ``finished``
        once they have all left."""
        self.running = False
        self.stopping = time.monotonic()
        self.bus.publish(self.keys.control, encode("control", self.keys.run_id, cmd="abort", reason=reason))
        self._check_done()


def _envelope(payload: bytes) -> Any:
    """The raw map of a message whose envelope failed the checks, for the error text."""
    try:
        return msgpack.unpackb(payload)
    except Exception:  # any garbage: there is simply nothing to report
        return None
