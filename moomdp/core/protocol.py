"""The wire protocol: key expressions, msgpack message schemas and their validation.

Every message is a msgpack map with ``v`` (schema version), ``kind`` and ``run`` (run
id). A state message carries one entry per trial in flight, each naming its trial,
episode and step, under a tick number that is never reused; an agent's answer is
the tick and one action byte per entry, in the entries' order, so a stale or foreign
message is recognised and one message serves many trials. The entries travel as
columns: each field is one byte string holding the values of every entry as a
little-endian array (``STATE_COLUMNS``), and objects as byte strings of codes
(:mod:`moomdp.core.codec`), so either end reads a whole tick with a few array operations.
The README documents every schema for clients in other languages.
"""

from __future__ import annotations

import logging
from collections import Counter
from dataclasses import dataclass
from typing import Any

import msgpack
import numpy as np

SCHEMA_VERSION = 5
MAX_PAYLOAD = 4 * 1024 * 1024

# done flags of a state entry
RUNNING, TERMINAL, TRUNCATED = 0, 1, 2
NO_ACTION = 255  # the action byte that answers an entry whose episode is over


U1, U4, F8 = np.dtype("u1"), np.dtype("<u4"), np.dtype("<f8")
STATE_COLUMNS = {"trial": U4, "episode": U4, "step": U4, "evaluation": U1, "reward": F8, "done": U1}
"""The per-entry fields of a state message and their array types."""
ACTION_COLUMNS = {"actions": U1, "entries": U4}
"""... of an action message: the action, and the agent's stored Q-values in that trial."""


class ProtocolError(ValueError):
    """A received message that is not valid; ``reason`` names the kind of fault."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


@dataclass(frozen=True)
class Keys:
    """The key expressions of one run, all under ``moomdp/<run_id>/``."""

    run_id: str

    @property
    def root(self) -> str:
        return f"moomdp/{self.run_id}"

    @property
    def config(self) -> str:
        return f"{self.root}/config"

    # A participant's own key for each of these, as for its actions, so that a router's
    # access control can keep anyone from speaking for another component.

    def ready(self, ident: str) -> str:
        return f"{self.root}/ready/{ident}"

    def ack(self, ident: str) -> str:
        return f"{self.root}/ack/{ident}"

    def report(self, ident: str) -> str:
        return f"{self.root}/report/{ident}"

    @property
    def episodes(self) -> str:
        return f"{self.root}/episodes"

    @property
    def state(self) -> str:
        return f"{self.root}/state"

    def action(self, agent: str) -> str:
        return f"{self.root}/action/{agent}"

    @property
    def actions(self) -> str:
        return f"{self.root}/action/*"

    @property
    def view(self) -> str:
        """The state messages for viewers: a droppable copy, a few per second."""
        return f"{self.root}/view"

    @property
    def result(self) -> str:
        return f"{self.root}/result"

    @property
    def control(self) -> str:
        return f"{self.root}/control"

    def alive(self, role: str, ident: str) -> str:
        return f"{self.root}/alive/{role}/{ident}"

    @property
    def alive_all(self) -> str:
        return f"{self.root}/alive/**"


def encode(kind: str, run_id: str, **fields: Any) -> bytes:
    """One message as msgpack bytes."""
    return msgpack.packb({"v": SCHEMA_VERSION, "kind": kind, "run": run_id, **fields})


def decode(payload: bytes, kind: str, run_id: str) -> dict[str, Any]:
    """Parse and check the envelope of a ``kind`` message of run ``run_id``.

    Raises:
        ProtocolError: not msgpack, not a map, another schema version, kind or run.
    """
    if len(payload) > MAX_PAYLOAD:
        raise ProtocolError("oversized")
    try:
        msg = msgpack.unpackb(payload, use_list=False, strict_map_key=False)
    except Exception as exc:  # msgpack raises several unrelated types on garbage
        raise ProtocolError("undecodable") from exc
    if not isinstance(msg, dict):
        raise ProtocolError("not a map")
    if msg.get("v") != SCHEMA_VERSION:
        raise ProtocolError("schema version")
    if msg.get("kind") != kind:
        raise ProtocolError("wrong kind")
    if msg.get("run") != run_id:
        raise ProtocolError("foreign run")
    return msg


def field(msg: dict[str, Any], name: str, typ: type | tuple[type, ...]) -> Any:
    """``msg[name]``, which must exist and be of ``typ`` (bools are not ints here)."""
    value = msg.get(name)
    if not isinstance(value, typ) or (isinstance(value, bool) and typ is not bool):
        raise ProtocolError(f"bad field {name}")
    return value


def columns(msg: dict[str, Any], types: dict[str, np.dtype]) -> dict[str, np.ndarray]:
    """The column fields ``types`` of ``msg`` as arrays, all of one length, in the
    order of ``types``.

    Raises:
        ProtocolError: a column is missing, not bytes, or of another length.
    """
    out, n = {}, -1
    for name, dtype in types.items():
        data = msg.get(name)
        if type(data) is not bytes:
            raise ProtocolError(f"bad field {name}")
        if n < 0:
            n = len(data) // dtype.itemsize
        if len(data) != n * dtype.itemsize:
            raise ProtocolError(f"bad field {name}")
        out[name] = np.frombuffer(data, dtype)
    return out


def column_bytes(types: dict[str, np.dtype], **arrays: Any) -> dict[str, bytes]:
    """``arrays`` as the byte strings of their ``types``, for :func:`encode`."""
    return {name: np.asarray(arrays[name]).astype(types[name], copy=False).tobytes() for name in types}


def int_row(row: Any, length: int, what: str) -> tuple[int, ...]:
    """A tuple of ``length`` ints (a per-trial entry or an object), else ProtocolError."""
    if not isinstance(row, tuple) or len(row) != length or not all(type(v) is int for v in row):
        raise ProtocolError(f"bad {what}")
    return row


def sender(key: str, msg: dict) -> str:
    """The ``id`` of a message on a participant's own key (``.../ready/<id>``), which
    must be the key's last chunk.

    Raises:
        ProtocolError: no id, or another component's key.
    """
    ident = field(msg, "id", str)
    if key.rpartition("/")[2] != ident:
        raise ProtocolError("sent on another component's key")
    return ident


class Rejections:
    """Counts invalid messages per (key, reason) and logs each kind once.

    Keys come from the sender (``action/<anything>``), so past ``MAX_KINDS`` kinds new
    keys are counted together: a flood of made-up keys cannot grow the table.
    """

    MAX_KINDS = 256

    def __init__(self, logger: logging.Logger) -> None:
        self.logger = logger
        self.counts: Counter[tuple[str, str]] = Counter()

    def add(self, key: str, reason: str) -> None:
        kind = (key, reason)
        if kind not in self.counts and len(self.counts) >= self.MAX_KINDS:
            kind = ("(other keys)", reason)
        if kind not in self.counts:
            self.logger.warning("rejected a message on %s: %s (further ones only counted)", key, reason)
        self.counts[kind] += 1

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def summary(self) -> dict[str, int]:
        return {f"{key} {reason}": n for (key, reason), n in sorted(self.counts.items())}
