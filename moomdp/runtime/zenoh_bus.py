"""The Zenoh implementation of :class:`moomdp.runtime.bus.Bus`."""

from __future__ import annotations

import json
import logging
import os
import socket
import sys
import tempfile
import threading
import time
from collections import deque
from collections.abc import Sequence

import zenoh

from moomdp.runtime.bus import Bus, Handler, Token, TokenHandler

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
SPIN = 0.002
"""Seconds a bus that has just run handlers polls for the next sample before it sleeps.
A lockstep step wakes every process several times; on a virtual machine a core that
went idle takes a few hundred microseconds to wake, and polling (yielding the core to
any thread that can run) keeps it awake between the messages of a step."""
NAP = 0.0005
"""Seconds a sleeping bus with streams waits for a sample of its other subscriptions
before it looks at its streams again: how late a stream sample can be seen after a
quiet spell."""
QUIET = 0.5
"""Seconds without a delivery after which a bus with streams naps ``QUIET_NAP`` at a
time instead: a component waiting for its run (or for a restarted peer) would spend a
tenth of a core on two thousand wake-ups a second."""
QUIET_NAP = 0.01
"""Seconds a quiet bus with streams naps: how late the first stream sample after a
quiet spell can be seen. An ordinary subscription's sample (a configuration, a control
message) still wakes it at once, and ends the quiet spell."""
MAX_QUEUED = 100_000
"""Samples waiting for dispatch before new ones are dropped (a polling bus's stream holds
its sender back instead). Lockstep traffic keeps a handful in flight, so only a flood
gets here; it then costs dropped samples (counted in ``dropped``; a lost step message
is sent again), never unbounded memory."""


class Inbox:
    """The deliveries of ordinary subscriptions, handed from Zenoh's threads to the
    dispatching one in arrival order.

    Not a ``queue.SimpleQueue``: in CPython 3.11 its ``get(timeout)`` blocks until the
    next ``put`` when the deadline passes between its first try at its lock and its
    recount of the time left, which a preemption of a few hundred microseconds on a
    busy machine does. Waiting for stream samples in naps of that length, an agent then
    slept through the steps until the env server gave up on it (about one run in
    a dozen with two runs on two cores). ``threading.Event.wait`` checks for that case.
    """

    def __init__(self) -> None:
        self._items: deque = deque()
        self._arrived = threading.Event()

    def put(self, item: object) -> None:
        self._items.append(item)
        self._arrived.set()

    def take(self) -> object | None:
        """The oldest delivery, or None."""
        return self._items.popleft() if self._items else None

    def __len__(self) -> int:
        return len(self._items)

    def wait(self, timeout: float) -> None:
        """Return once a delivery is waiting, or after ``timeout`` s."""
        self._arrived.clear()
        if not self._items:  # one put between the check and the clear sets it again
            self._arrived.wait(timeout)


class BusError(RuntimeError):
    """The bus could not be opened or configured; the message says why."""


def _first_line(exc: BaseException) -> str:
    return str(exc).split(" at /")[0].strip().splitlines()[0]


def zenoh_config(
    mode: str,
    connect: Sequence[str] = (),
    listen: Sequence[str] = (),
    config_file: str | None = None,
) -> zenoh.Config:
    """A session config: ``config_file`` as given (TLS, auth, a remote router), else
    the safe local default (no multicast scouting, no gossip). Endpoints given
    explicitly override the file's."""
    try:
        if config_file:
            conf = zenoh.Config.from_file(config_file)
        else:
            conf = zenoh.Config()
            conf.insert_json5("mode", f'"{mode}"')
            conf.insert_json5("scouting/multicast/enabled", "false")
            conf.insert_json5("scouting/gossip/enabled", "false")
        if connect:
            conf.insert_json5("connect/endpoints", _json_list(connect))
        if listen:
            conf.insert_json5("listen/endpoints", _json_list(listen))
    except (zenoh.ZError, ValueError, OSError) as exc:
        where = f" in {config_file}" if config_file else ""
        raise BusError(f"invalid Zenoh configuration{where}: {_first_line(exc)}") from None
    return conf


def _json_list(items: Sequence[str]) -> str:
    return "[" + ",".join(f'"{e}"' for e in items) + "]"


def _login_hint(config: zenoh.Config) -> str:
    """Why a session with credentials could not open, when its router is there: Zenoh
    says only that it could not connect, whether or not the router refused the login."""
    if json.loads(config.get_json("transport/auth/usrpwd/user") or "null") is None:
        return ""
    for endpoint in json.loads(config.get_json("connect/endpoints") or "[]"):
        host, _, port = endpoint.partition("/")[2].rpartition(":")
        try:
            with socket.create_connection((host.strip("[]"), int(port)), timeout=1.0):
                return f" (the router at {endpoint} answers: authentication failed; check user and password)"
        except (OSError, ValueError):
            continue
    return ""


class _StderrHeld:
    """Hold what is written to file descriptor 2 (where Rust's panics go) in a file
    while the block runs, then pass it on, unless ``discard`` was set."""

    def __init__(self) -> None:
        self.discard = False

    def __enter__(self) -> _StderrHeld:
        sys.stderr.flush()
        self._saved = os.dup(2)
        self._held = tempfile.TemporaryFile()
        os.dup2(self._held.fileno(), 2)
        return self

    def __exit__(self, *exc: object) -> None:
        os.dup2(self._saved, 2)
        os.close(self._saved)
        if not self.discard:
            self._held.seek(0)
            sys.stderr.flush()
            os.write(2, self._held.read())
        self._held.close()


class ZenohBus(Bus):
    """A Zenoh session whose handlers run in :meth:`dispatch`, which polls for up to
    ``spin`` seconds after a busy dispatch before it sleeps.

    Samples of an ordinary subscription come through a callback, which holds the
    interpreter lock on Zenoh's callback thread to put them in the :class:`Inbox`, so
    all of them keep one order. A stream's samples wait in a Zenoh channel that
    :meth:`dispatch` reads directly: no thread hop and no lock handed over per sample
    (docs/performance.md has what that saves). Nothing wakes the dispatching thread for
    them, so it naps ``NAP`` at a time while it waits (``QUIET_NAP`` once quiet). A bus
    that does not poll (``spin`` 0) therefore takes its streams' samples through the
    callback too, which wakes it at once: it sleeps between samples instead of polling,
    the better choice when two runs share the cores.
    """

    def __init__(self, config: zenoh.Config, spin: float = SPIN) -> None:
        zenoh.init_log_from_env_or("error")
        with _StderrHeld() as held:
            try:
                self._session = zenoh.open(config)
            except zenoh.ZError as exc:
                raise BusError(
                    f"cannot open a Zenoh session: {_first_line(exc)}{_login_hint(config)}"
                ) from None
            except BaseException as exc:  # pyo3's PanicException derives from BaseException
                if type(exc).__name__ != "PanicException":
                    raise
                # e.g. a malformed ZENOH_RUNTIME, which Zenoh reads when it opens its first
                # session; its panic message and backtrace on stderr say no more than this
                held.discard = True
                raise BusError(
                    f"cannot open a Zenoh session: Zenoh panicked ({_first_line(exc)[:100]}); "
                    "check the ZENOH_* environment variables"
                ) from None
        self._inbox = Inbox()
        self._streams: list[tuple[zenoh.Subscriber, Handler]] = []
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._declared: list = []
        self.dropped = 0
        self.routes = config.get_json("mode") == '"router"'
        self.spin = spin
        self._busy = False  # the last dispatch ran handlers: traffic is flowing
        self._last_delivery = time.perf_counter()

    def publish(self, key: str, payload: bytes, droppable: bool = False) -> None:
        pub = self._publishers.get(key)
        if pub is None:
            # Step messages must never be dropped: BLOCK instead of the default DROP,
            # which a router then holds back for a subscriber that reads slowly.
            congestion = zenoh.CongestionControl.DROP if droppable else zenoh.CongestionControl.BLOCK
            pub = self._publishers[key] = self._session.declare_publisher(
                key, congestion_control=congestion, express=not droppable
            )
        pub.put(payload)

    def subscribe(self, key_expr: str, handler: Handler, stream: bool = False) -> None:
        if stream and self.spin > 0:
            channel = zenoh.handlers.FifoChannel(MAX_QUEUED)
            sub = self._session.declare_subscriber(key_expr, channel)
            self._declared.append(sub)
            self._streams.append((sub, handler))
            return
        inbox = self._inbox

        def on_sample(sample: zenoh.Sample) -> None:
            if len(inbox) < MAX_QUEUED:
                inbox.put((handler, str(sample.key_expr), sample.payload.to_bytes()))
            else:
                self.dropped += 1

        self._declared.append(self._session.declare_subscriber(key_expr, on_sample))

    def declare_token(self, key: str) -> Token:
        token = _ZenohToken(self._session.liveliness().declare_token(key))
        self._declared.append(token)
        return token

    def live_tokens(self, key_expr: str, timeout: float) -> list[str]:
        replies = self._session.liveliness().get(key_expr, timeout=timeout)
        return sorted(str(r.ok.key_expr) for r in replies if r.ok is not None)

    def watch_tokens(self, key_expr: str, handler: TokenHandler) -> None:
        put = self._inbox.put

        def on_change(sample: zenoh.Sample) -> None:
            put((handler, str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT))

        self._declared.append(
            self._session.liveliness().declare_subscriber(key_expr, on_change, history=True)
        )

    def dispatch(self, timeout: float) -> int:
        start = time.perf_counter()
        deadline = start + timeout
        spin_until = start + min(self.spin, timeout) if self._busy else start
        while True:
            ran = self._run_waiting()
            now = time.perf_counter()
            if ran:
                self._last_delivery = now
            if ran or now >= deadline:
                self._busy = ran > 0
                return ran
            if now < spin_until:
                os.sched_yield()
                continue
            # with streams to look at, wake every NAP (QUIET_NAP once quiet); without,
            # sleep until a sample
            nap = NAP if now - self._last_delivery < QUIET else QUIET_NAP
            self._inbox.wait(min(nap, deadline - now) if self._streams else deadline - now)

    def _run_waiting(self) -> int:
        """Run every delivery waiting now, streams' and others'; return how many."""
        ran, inbox = 0, self._inbox
        while True:
            before = ran
            while (delivery := inbox.take()) is not None:
                handler, key, arg = delivery
                handler(key, arg)
                ran += 1
            for sub, handler in self._streams:
                while (sample := sub.try_recv()) is not None:
                    handler(str(sample.key_expr), sample.payload.to_bytes())
                    ran += 1
            if ran == before:
                return ran

    def close(self) -> None:
        for entity in reversed(self._declared):
            entity.undeclare()  # a second undeclare of a token is a no-op
        for pub in self._publishers.values():
            pub.undeclare()
        self._declared.clear()
        self._publishers.clear()
        try:
            self._session.close()
        except zenoh.ZError as exc:
            # a peer that stopped reading (a suspended viewer) can keep its link from
            # closing in time; this session is done with all the same
            logging.getLogger("moomdp.bus").warning("Zenoh session closed uncleanly: %s", _first_line(exc))


class _ZenohToken(Token):
    def __init__(self, token: zenoh.LivelinessToken) -> None:
        self._token: zenoh.LivelinessToken | None = token

    def undeclare(self) -> None:
        if self._token is not None:
            self._token.undeclare()
            self._token = None
