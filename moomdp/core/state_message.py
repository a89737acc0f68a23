"""A state message read in compiled code, for an agent's tick in one call.

The Python reader (:func:`moomdp.core.protocol.decode`, then one array per column and
class) costs about ten msgpack and numpy calls a tick, and in an agent's own process,
whose caches the other processes of a step have just run through, each costs several
times what it does in a loop. An agent node with one built-in learner reads the message
inside its compiled call instead (:func:`moomdp.learners.agent.observe_message`):
:func:`read` finds each field's bytes in the payload and :func:`entries` copies the
columns and objects out as the kernels take them.

It reads the messages as the env server writes them: one msgpack map holding each key
of the schema once and no other, integers unsigned, byte strings as ``bin``, nothing
after the map. On anything else it returns :data:`UNREAD` and the caller reads the
message in Python, which takes every valid message and names the fault of an invalid
one; so both readers give every message the same outcome, and the Python one stays
the reference.
"""

from __future__ import annotations

import numpy as np

from moomdp.core.codec import StateCodec
from moomdp.core.compiled import kernel
from moomdp.core.protocol import SCHEMA_VERSION, STATE_COLUMNS

UNREAD = -1
"""What :func:`read` returns for a message it leaves to the Python reader."""
V, KIND, RUN, TICK, OBJECTS = range(5)
COLUMN = 5  # the first of STATE_COLUMNS, in their order
STATE, RUN_ID = COLUMN + len(STATE_COLUMNS), COLUMN + len(STATE_COLUMNS) + 1  # expected values
CLASSES = RUN_ID + 1  # the first class name
KEYS = ("v", "kind", "run", "tick", "objects", *STATE_COLUMNS)
ITEMSIZE = np.array([dtype.itemsize for dtype in STATE_COLUMNS.values()], np.int64)


class StateSchema:
    """What :func:`read` matches a state message of run ``run_id`` against, whose
    objects ``codec`` codes.

    ``names`` holds, one after the other, the message's keys (:data:`KEYS`), the values
    its ``kind`` and ``run`` must have, and the class names, each ending at its entry of
    ``ends``; ``classes`` is (count, bytes per code) per class.
    """

    def __init__(self, run_id: str, codec: StateCodec) -> None:
        encoded = [word.encode() for word in (*KEYS, "state", run_id, *codec.counts)]
        self.names = np.frombuffer(b"".join(encoded), np.uint8)
        self.ends = np.cumsum([len(e) for e in encoded]).astype(np.int64)
        self.classes = np.array(
            [(count, codec.dtype[name].itemsize) for name, count in codec.counts.items()], np.int64
        ).reshape(-1, 2)


@kernel(inline=True)
def _uint(p, i, size):
    """The big-endian unsigned integer of ``size`` bytes at ``p[i]``."""
    value = np.int64(0)
    for k in range(size):
        value = (value << 8) | np.int64(p[i + k])
    return value


@kernel(inline=True)
def _head(p, i):
    """The msgpack item at ``p[i]``: (kind, value, where its body starts), kind 0 an
    unsigned integer (value it), 1 a map (value its size), 2 a str and 3 a bin (value
    its length in bytes, the body following); kind -1 anything else or past the end."""
    n = len(p)
    if i >= n:
        return -1, 0, i
    b = np.int64(p[i])
    if b <= 0x7F:
        return 0, b, i + 1
    if b <= 0x8F:
        return 1, b - 0x80, i + 1
    if 0xA0 <= b <= 0xBF:
        return 2, b - 0xA0, i + 1
    sizes = (1, 2, 4, 8)
    if 0xCC <= b <= 0xCF:  # uint 8-64
        size = sizes[b - 0xCC]
        if i + 1 + size > n or (size == 8 and p[i + 1] >= 0x80):
            return -1, 0, i
        return 0, _uint(p, i + 1, size), i + 1 + size
    if b == 0xDE or b == 0xDF:  # map 16, 32
        size = 2 if b == 0xDE else 4
        kind = 1
    elif 0xD9 <= b <= 0xDB:  # str 8-32
        size, kind = sizes[b - 0xD9], 2
    elif 0xC4 <= b <= 0xC6:  # bin 8-32
        size, kind = sizes[b - 0xC4], 3
    else:
        return -1, 0, i
    if i + 1 + size > n:
        return -1, 0, i
    return kind, _uint(p, i + 1, size), i + 1 + size


@kernel(inline=True)
def _which(p, at, length, names, ends, first, last):
    """Which of the words ``first`` to ``last - 1`` of ``names`` the ``length`` bytes
    at ``p[at]`` are, or -1."""
    for w in range(first, last):
        start = ends[w - 1] if w else 0
        if ends[w] - start == length:
            same = True
            for k in range(length):
                if p[at + k] != names[start + k]:
                    same = False
                    break
            if same:
                return w
    return -1


@kernel
def read(p, names, ends, classes, spans):
    """Find the fields of state message ``p`` (see :class:`StateSchema`): per key and
    class, ``spans`` gets where its bytes start and how many there are (the value itself
    for ``v`` and ``tick``). Returns the number of entries, or :data:`UNREAD`."""
    n_keys, n_classes = COLUMN + len(ITEMSIZE), len(classes)
    spans[:] = -1
    kind, size, i = _head(p, 0)
    if kind != 1 or size != n_keys:
        return UNREAD
    for _ in range(n_keys):
        kind, length, i = _head(p, i)
        if kind != 2 or i + length > len(p):
            return UNREAD
        key = _which(p, i, length, names, ends, 0, n_keys)
        if key < 0 or spans[key, 0] >= 0:
            return UNREAD
        kind, value, i = _head(p, i + length)
        if key == V or key == TICK:
            if kind != 0:
                return UNREAD
            spans[key, 0] = value
            continue
        if key == OBJECTS:
            if kind != 1 or value != n_classes:
                return UNREAD
            spans[key, 0] = i
            for _ in range(n_classes):
                kind, length, i = _head(p, i)
                if kind != 2 or i + length > len(p):
                    return UNREAD
                c = _which(p, i, length, names, ends, CLASSES, CLASSES + n_classes)
                if c < 0 or spans[c, 0] >= 0:
                    return UNREAD
                kind, length, i = _head(p, i + length)
                if kind != 3 or i + length > len(p):
                    return UNREAD
                spans[c, 0], spans[c, 1] = i, length
                i += length
            continue
        if kind != (2 if key == KIND or key == RUN else 3) or i + value > len(p):
            return UNREAD
        spans[key, 0], spans[key, 1] = i, value
        i += value
    if i != len(p) or spans[V, 0] != SCHEMA_VERSION:
        return UNREAD
    for key, word in ((KIND, STATE), (RUN, RUN_ID)):
        if _which(p, spans[key, 0], spans[key, 1], names, ends, word, word + 1) != word:
            return UNREAD
    n = spans[COLUMN, 1] // ITEMSIZE[0]
    for c in range(len(ITEMSIZE)):
        if spans[COLUMN + c, 1] != n * ITEMSIZE[c]:
            return UNREAD
    for c in range(n_classes):
        if spans[CLASSES + c, 1] != n * classes[c, 0] * classes[c, 1]:
            return UNREAD
    return n


@kernel(inline=True)
def _column(p, span, dtype, n):
    out = np.empty(n, dtype)
    out.view(np.uint8)[:] = p[span[0] : span[0] + span[1]]
    return out


@kernel
def entries(p, spans, classes, n):
    """The columns and objects of a message :func:`read` took, as the tuple the agents'
    kernels take (:class:`moomdp.learners.agent.Entries`: every class's codes in one
    (n, objects) uint16 array, class after class)."""
    objects = np.empty((n, classes[:, 0].sum()), np.uint16)
    at = 0
    for c in range(len(classes)):
        count, wide = classes[c, 0], classes[c, 1] == 2
        start = spans[CLASSES + c, 0]
        for e in range(n):
            for o in range(count):
                k = start + (e * count + o) * classes[c, 1]
                objects[e, at + o] = p[k] | (np.uint16(p[k + 1]) << 8) if wide else p[k]
        at += count
    return (
        _column(p, spans[COLUMN], np.uint32, n),
        _column(p, spans[COLUMN + 1], np.uint32, n),
        _column(p, spans[COLUMN + 2], np.uint32, n),
        _column(p, spans[COLUMN + 3], np.uint8, n),
        _column(p, spans[COLUMN + 4], np.float64, n),
        _column(p, spans[COLUMN + 5], np.uint8, n),
        objects,
    )
