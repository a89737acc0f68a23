"""Objects on the wire as integer codes.

An object's code is the index of its attribute values among all the values its class
allows, in sorted order (a mixed-radix number: on a 5×5 grid a miner at (x, y) is
``5 * x + y``; gold, whose coordinates also take -1, is ``6 * (x + 1) + (y + 1)``).
A state message carries each class's objects, for every trial of the tick, as one
byte string of codes (trial after trial, objects in id order), one byte per object
(two, little-endian, for a class with more than 256 values). An agent node reads it
as an (entries, objects) numpy array and checks it with one ``max``. Codes sort like
the attribute tuples, so multisets (sorted codes) mean what they did.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from moomdp.core.formalism import ObjectClass
from moomdp.core.protocol import ProtocolError


class StateCodec:
    """Codes for ``counts[name]`` objects of each class in ``classes``."""

    def __init__(self, classes: Sequence[ObjectClass], counts: Mapping[str, int]) -> None:
        self.values: dict[str, list[tuple[int, ...]]] = {c.name: sorted(c.object_states()) for c in classes}
        self.codes = {name: {v: code for code, v in enumerate(vs)} for name, vs in self.values.items()}
        self.counts = {name: counts[name] for name in self.values}
        self.wide = {name: len(vs) > 256 for name, vs in self.values.items()}
        self.dtype = {name: np.dtype("<u2" if wide else "u1") for name, wide in self.wide.items()}

    def code(self, state: Mapping[str, Sequence[Sequence[int]]]) -> dict[str, list[int]]:
        """A concrete state (attribute values per object) as codes."""
        return {name: [codes[tuple(o)] for o in state[name]] for name, codes in self.codes.items()}

    def encode(self, state: Mapping[str, Sequence[Sequence[int]]]) -> dict[str, bytes]:
        """A concrete state (attribute values per object) as it goes on the wire."""
        return {
            name: np.array([codes[tuple(o)] for o in state[name]], self.dtype[name]).tobytes()
            for name, codes in self.codes.items()
        }

    def arrays(self, objects: object, n: int) -> dict[str, np.ndarray]:
        """The objects of ``n`` states as received, to an (n, count) array of codes per
        class, without checking the codes (an agent node's kernel does, entry by entry).

        Raises:
            ProtocolError: a class is missing, or an object count is wrong.
        """
        if not isinstance(objects, dict):
            raise ProtocolError("bad objects")
        state = {}
        for name, count in self.counts.items():
            data = objects.get(name)
            dtype = self.dtype[name]
            if type(data) is not bytes or len(data) != n * count * dtype.itemsize:
                raise ProtocolError(f"bad {name} objects")
            state[name] = np.frombuffer(data, dtype).reshape(n, count)
        return state

    def decode(self, objects: object, n: int) -> dict[str, np.ndarray]:
        """:meth:`arrays`, with every code checked.

        Raises:
            ProtocolError: a class is missing, an object count or code is wrong.
        """
        state = self.arrays(objects, n)
        for name, codes in state.items():
            if codes.size and codes.max() >= len(self.values[name]):
                raise ProtocolError(f"bad {name} objects")
        return state

    def pack(self, codes: Mapping[str, np.ndarray]) -> dict[str, bytes]:
        """Coded objects of a batch of states, (n, count) per class, as they go on the wire."""
        return {name: codes[name].astype(self.dtype[name], copy=False).tobytes() for name in self.counts}

    def attributes(self, objects: Mapping[str, Sequence[int]]) -> dict[str, list[tuple[int, ...]]]:
        """Decoded codes back to attribute values (for display)."""
        return {name: [self.values[name][c] for c in codes] for name, codes in objects.items()}
