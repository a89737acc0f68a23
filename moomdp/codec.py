"""Object states as small integer codes, and κ keys as single ints.

The env server sends each object as the integer code of its attribute values, in
one array for the whole tick: the agent node checks a whole tick with one range test
per class and computes κ for every trial with a few array operations. Codes number
the object states in sorted order, so they sort like the attribute tuples and
multisets (sorted codes) mean what they did. A row of κ codes then packs into one
int: hashed in O(1) and a fraction of a tuple's memory.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from moomdp.formalism import BatchState, Layout, ObjectClass, abstract_state
from moomdp.protocol import ProtocolError

_INT64_KEYS = 2**63


class StateCodec:
    """Codes for ``counts[name]`` objects of each class in ``classes``, in that order.

    Attributes:
        dtype: the wire type of one code (one byte while every class has at most 256
            object states, else a big-endian uint16).
        width: codes per state (every object of every class).
    """

    def __init__(self, classes: Sequence[ObjectClass], counts: Mapping[str, int]) -> None:
        self.classes = {cls.name: cls for cls in classes}
        layout, start = [], 0
        for cls in classes:
            layout.append((cls.name, start, start + counts[cls.name]))
            start += counts[cls.name]
        self.layout: Layout = tuple(layout)
        self.width = start
        self.radix = max(len(cls.values) for cls in classes)
        self.dtype = np.dtype(np.uint8) if self.radix <= 256 else np.dtype(">u2")

    def encode(self, state: BatchState, rows: np.ndarray) -> np.ndarray:
        """The states ``rows`` of a batch as codes, ``(len(rows), width)``."""
        columns = [cls.code(state[name][rows]) for name, cls in self.classes.items()]
        return np.concatenate(columns, axis=1).astype(self.dtype)

    def encode_one(self, state: Mapping[str, Sequence[Sequence[int]]]) -> np.ndarray:
        """One state of plain lists as a row of codes."""
        batch = {name: np.array([state[name]]) for name in self.classes}
        return self.encode(batch, np.arange(1))[0]

    def parse(self, blob: object, n: int) -> np.ndarray:
        """``n`` states of codes as received.

        Raises:
            ProtocolError: not bytes of the right size, or a code out of range.
        """
        if not isinstance(blob, bytes) or len(blob) != n * self.width * self.dtype.itemsize:
            raise ProtocolError("bad objects")
        codes = np.frombuffer(blob, self.dtype).reshape(n, self.width)
        for name, start, end in self.layout:
            if n and codes[:, start:end].max() >= len(self.classes[name].values):
                raise ProtocolError(f"bad {name} objects")
        return codes

    def decode(self, codes: np.ndarray) -> dict[str, list[tuple[int, ...]]]:
        """One row of codes back to attribute values per object (for display)."""
        rows = {name: codes[start:end].tolist() for name, start, end in self.layout}
        return {name: [cls.values[c] for c in rows[name]] for name, cls in self.classes.items()}

    def keys(self, codes: np.ndarray, agent_class: str, agent: int, abstracted: frozenset[str]) -> list[int]:
        """κ(s, z) of every row of ``codes``, each packed into one int."""
        rows = abstract_state(codes, self.layout, agent_class, agent, abstracted)
        length = rows.shape[1]
        if self.radix**length < _INT64_KEYS:
            weights = self.radix ** np.arange(length - 1, -1, -1, dtype=np.int64)
            return (rows.astype(np.int64) @ weights).tolist()
        blob = rows.astype(">u2").tobytes()
        size = 2 * length
        return [int.from_bytes(blob[i : i + size]) for i in range(0, len(blob), size)]
