"""The bus interface the components talk through, and its in-process loopback.

Components never see threads: a bus queues every delivery (a sample for a
subscription, a liveliness change for a token watcher) and runs the handlers in the
caller's thread from :meth:`Bus.dispatch`. Delivery semantics, shared by both
implementations: each subscriber gets every matching publication, in publication
order per publisher, as bytes; a token watcher first gets every live token, then
each appearance and disappearance. Deliveries of different subscriptions keep their
order too, except a stream's (``subscribe(..., stream=True)``): the lockstep data
path, ordered only within its own subscription, for the least latency.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable

Handler = Callable[[str, bytes], None]
TokenHandler = Callable[[str, bool], None]


class Token(ABC):
    """A declared liveliness token."""

    @abstractmethod
    def undeclare(self) -> None:
        """Withdraw the token: watchers see this component leave."""


class Bus(ABC):
    """A publish/subscribe bus with liveliness tokens."""

    dropped: int = 0
    """Samples dropped because the dispatch queue was full."""
    routes: bool = False
    """Whether this bus is the router the other components meet at, so that closing it
    cuts them off from each other."""

    @abstractmethod
    def publish(self, key: str, payload: bytes, droppable: bool = False) -> None:
        """Send ``payload`` to every subscription matching ``key``; never drops it,
        unless ``droppable``: then a subscriber that cannot keep up loses it rather than
        hold the sender back (what viewers receive)."""

    @abstractmethod
    def subscribe(self, key_expr: str, handler: Handler, stream: bool = False) -> None:
        """Deliver every publication matching ``key_expr`` to ``handler(key, payload)``;
        ``stream``: the data of every step, which may overtake other subscriptions'."""

    @abstractmethod
    def declare_token(self, key: str) -> Token:
        """Announce this component as alive under ``key`` until withdrawn or closed."""

    @abstractmethod
    def live_tokens(self, key_expr: str, timeout: float) -> list[str]:
        """The tokens matching ``key_expr`` alive now (waiting up to ``timeout`` s)."""

    @abstractmethod
    def watch_tokens(self, key_expr: str, handler: TokenHandler) -> None:
        """Call ``handler(key, alive)`` for each token matching ``key_expr`` that is
        alive now and for every later appearance or disappearance."""

    @abstractmethod
    def dispatch(self, timeout: float) -> int:
        """Run queued deliveries, waiting up to ``timeout`` s for the first one;
        return how many ran."""

    @abstractmethod
    def close(self) -> None:
        """Release the bus; no delivery runs afterwards."""


def key_matches(key_expr: str, key: str) -> bool:
    """Whether concrete ``key`` matches ``key_expr`` (``*``: one chunk, ``**``: any)."""
    return _match(key_expr.split("/"), key.split("/"))


def _match(pattern: list[str], chunks: list[str]) -> bool:
    if not pattern:
        return not chunks
    head, rest = pattern[0], pattern[1:]
    if head == "**":
        return any(_match(rest, chunks[i:]) for i in range(len(chunks) + 1))
    return bool(chunks) and head in ("*", chunks[0]) and _match(rest, chunks[1:])


class LoopbackBus(Bus):
    """Every component in one process and one thread; deliveries queue in FIFO order."""

    def __init__(self) -> None:
        self._subs: list[tuple[str, Handler]] = []
        self._watchers: list[tuple[str, TokenHandler]] = []
        self._tokens: set[str] = set()
        self._queue: deque[tuple[Callable, str, object]] = deque()
        self._routes: dict[str, list[Handler]] = {}

    def publish(self, key: str, payload: bytes, droppable: bool = False) -> None:
        handlers = self._routes.get(key)
        if handlers is None:
            handlers = self._routes[key] = [h for expr, h in self._subs if key_matches(expr, key)]
        for handler in handlers:
            self._queue.append((handler, key, bytes(payload)))

    def subscribe(self, key_expr: str, handler: Handler, stream: bool = False) -> None:
        self._subs.append((key_expr, handler))
        self._routes.clear()

    def declare_token(self, key: str) -> Token:
        self._tokens.add(key)
        self._notify(key, True)
        return _LoopbackToken(self, key)

    def _withdraw(self, key: str) -> None:
        if key in self._tokens:
            self._tokens.discard(key)
            self._notify(key, False)

    def _notify(self, key: str, alive: bool) -> None:
        for expr, handler in self._watchers:
            if key_matches(expr, key):
                self._queue.append((handler, key, alive))

    def live_tokens(self, key_expr: str, timeout: float) -> list[str]:
        return sorted(k for k in self._tokens if key_matches(key_expr, k))

    def watch_tokens(self, key_expr: str, handler: TokenHandler) -> None:
        self._watchers.append((key_expr, handler))
        for key in sorted(self._tokens):
            if key_matches(key_expr, key):
                self._queue.append((handler, key, True))

    def close(self) -> None:
        self._queue.clear()

    def dispatch(self, timeout: float, limit: int = 10_000) -> int:
        queue = self._queue
        if not queue:
            # Nothing can arrive from outside: only a component's timer is left.
            time.sleep(min(timeout, 0.005))
            return 0
        ran = 0
        while queue and ran < limit:
            handler, key, arg = queue.popleft()
            handler(key, arg)
            ran += 1
        return ran


class _LoopbackToken(Token):
    def __init__(self, bus: LoopbackBus, key: str) -> None:
        self._bus, self._key = bus, key

    def undeclare(self) -> None:
        self._bus._withdraw(self._key)
