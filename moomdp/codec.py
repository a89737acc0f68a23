"""Received objects as small integer codes, and κ keys as single ints.

An agent node checks every object it receives and keys its Q-table with κ(s, z).
Mapping each possible row ``(id, *attributes)`` to the integer code of its attribute
values does the check, strips the id and encodes in one dict lookup; codes sort like
the attribute tuples, so multisets (sorted codes) mean what they did. A key of codes
then packs into one int: hashed in O(1) and a fraction of a tuple's memory.
"""

from __future__ import annotations

from array import array
from collections.abc import Mapping, Sequence

from moomdp.formalism import ObjectClass
from moomdp.protocol import ProtocolError


class StateCodec:
    """Codes for ``counts[name]`` objects of each class in ``classes``."""

    def __init__(self, classes: Sequence[ObjectClass], counts: Mapping[str, int]) -> None:
        self.tables: dict[str, list[dict[tuple, int]]] = {}
        self.codes: dict[str, dict[tuple, int]] = {}
        for cls in classes:
            values = sorted(cls.object_states())
            self.codes[cls.name] = {v: code for code, v in enumerate(values)}
            self.tables[cls.name] = [
                {(i, *v): code for code, v in enumerate(values)} for i in range(counts[cls.name])
            ]
        wide = max(len(c) for c in self.codes.values()) > 256
        self.pack = _pack_wide if wide else _pack_bytes

    def decode(self, objects: object) -> dict[str, list[int]]:
        """``{class: [[id, *attributes], ...]}`` as received, to codes in id order.

        Raises:
            ProtocolError: a class is missing, an object count, id or value is wrong.
        """
        if not isinstance(objects, dict):
            raise ProtocolError("bad objects")
        state = {}
        for name, tables in self.tables.items():
            rows = objects.get(name)
            if not isinstance(rows, tuple) or len(rows) != len(tables):
                raise ProtocolError(f"bad {name} objects")
            try:
                state[name] = list(map(dict.__getitem__, tables, rows))
            except (KeyError, TypeError):
                raise ProtocolError(f"bad {name} objects") from None
        return state

    def encode(self, state: Mapping[str, Sequence[Sequence[int]]]) -> dict[str, list[int]]:
        """A concrete state (attribute values per object) to codes."""
        return {name: [self.codes[name][tuple(o)] for o in state[name]] for name in self.tables}


def _pack_bytes(key: Sequence[int]) -> int:
    return int.from_bytes(bytes(key))


def _pack_wide(key: Sequence[int]) -> int:
    return int.from_bytes(array("H", key).tobytes())
