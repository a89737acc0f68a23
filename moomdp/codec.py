"""Objects on the wire as integer codes, and κ keys as single ints.

An object's code is the index of its attribute values among all the values its class
allows, in sorted order (a mixed-radix number: on a 5×5 grid a miner at (x, y) is
``5 * x + y``; gold, whose coordinates also take -1, is ``6 * (x + 1) + (y + 1)``).
A state message carries each class's objects as one byte string of codes in id
order, one byte per object (two, little-endian, for a class with more than 256
values), so an agent node checks a whole class with a length and a ``max`` and never
rebuilds a row. Codes sort like the attribute tuples, so multisets (sorted codes)
mean what they did, and a key of codes packs into one int: hashed in O(1) and a
fraction of a tuple's memory.
"""

from __future__ import annotations

import sys
from array import array
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

from moomdp.formalism import ObjectClass
from moomdp.protocol import ProtocolError

if TYPE_CHECKING:
    from moomdp.goldmine import Goldmine


class StateCodec:
    """Codes for ``counts[name]`` objects of each class in ``classes``."""

    def __init__(self, classes: Sequence[ObjectClass], counts: Mapping[str, int]) -> None:
        self.values: dict[str, list[tuple[int, ...]]] = {c.name: sorted(c.object_states()) for c in classes}
        self.codes = {name: {v: code for code, v in enumerate(vs)} for name, vs in self.values.items()}
        self.counts = {name: counts[name] for name in self.values}
        self.wide = {name: len(vs) > 256 for name, vs in self.values.items()}
        self.pack = _pack_wide if any(self.wide.values()) else _pack_bytes

    @classmethod
    def of(cls, domain: Goldmine) -> StateCodec:
        """The codec of ``domain``'s dynamic objects, which is what a state message carries."""
        return cls(domain.dynamic_classes, domain.object_counts)

    def code(self, state: Mapping[str, Sequence[Sequence[int]]]) -> dict[str, list[int]]:
        """A concrete state (attribute values per object) as codes."""
        return {name: [codes[tuple(o)] for o in state[name]] for name, codes in self.codes.items()}

    def wire(self, codes: Mapping[str, list[int]]) -> dict[str, bytes]:
        """Codes (a list per class) as they go on the wire."""
        return {
            name: _wide_bytes(codes[name]) if wide else bytes(codes[name]) for name, wide in self.wide.items()
        }

    def encode(self, state: Mapping[str, Sequence[Sequence[int]]]) -> dict[str, bytes]:
        """A concrete state (attribute values per object) as it goes on the wire."""
        return self.wire(self.code(state))

    def decode(self, objects: object) -> dict[str, Sequence[int]]:
        """Received objects to codes in id order, each one checked.

        Raises:
            ProtocolError: a class is missing, an object count or code is wrong.
        """
        if not isinstance(objects, dict):
            raise ProtocolError("bad objects")
        state = {}
        for name, count in self.counts.items():
            data = objects.get(name)
            wide = self.wide[name]
            if type(data) is not bytes or len(data) != count * (2 if wide else 1):
                raise ProtocolError(f"bad {name} objects")
            codes = _wide_codes(data) if wide else data
            if count and max(codes) >= len(self.values[name]):
                raise ProtocolError(f"bad {name} objects")
            state[name] = codes
        return state

    def attributes(self, objects: Mapping[str, Sequence[int]]) -> dict[str, list[tuple[int, ...]]]:
        """Decoded codes back to attribute values (for display)."""
        return {name: [self.values[name][c] for c in codes] for name, codes in objects.items()}


def _wide_bytes(codes: list[int]) -> bytes:
    data = array("H", codes)
    if sys.byteorder == "big":
        data.byteswap()
    return data.tobytes()


def _wide_codes(data: bytes) -> list[int]:
    codes = array("H")
    codes.frombytes(data)
    if sys.byteorder == "big":
        codes.byteswap()
    return codes.tolist()


def _pack_bytes(key: Sequence[int]) -> int:
    return int.from_bytes(bytes(key))


def _pack_wide(key: Sequence[int]) -> int:
    return int.from_bytes(array("H", key).tobytes())
