"""The step messages, a tick's state and the agents' answers, read and written in
compiled code, for a tick in one call.

The Python reader (:func:`moomdp.core.protocol.decode`, then one array per column and
class) costs about ten msgpack and numpy calls a message, the writer as many, and in a
component's own process, whose caches the other processes of a step have just run
through, each costs several times what it does in a loop. So an agent node with one
built-in learner reads the state message inside its compiled call
(:func:`moomdp.learners.agent.observe_message`): :func:`read` finds each field's bytes
in the payload and :func:`entries` copies the columns and objects out as the kernels
take them, and :func:`write_answer` writes its answer. The env server writes the state
message in one call, :func:`write`, and reads each answer in one,
:func:`read_answer` (:func:`moomdp.runtime.episode.take_answer`).

Both writers write the very bytes of :func:`moomdp.core.protocol.encode`. The readers
read the messages as the components write them: one msgpack map holding each key of
the schema once and no other, integers unsigned, byte strings as ``bin``, nothing after
the map. On anything else they return :data:`UNREAD` and the caller reads the message
in Python, which takes every valid message and names the fault of an invalid one; so
both readers give every message the same outcome, and the Python one stays the
reference.
"""

from __future__ import annotations

import msgpack
import numpy as np

from moomdp.core.codec import StateCodec
from moomdp.core.compiled import kernel
from moomdp.core.protocol import ACTION_COLUMNS, SCHEMA_VERSION, STATE_COLUMNS

UNREAD = -1
"""What a reader returns for a message it leaves to the Python reader."""
UINT, MAP, STR, BIN = range(4)
"""The kinds of a field's value (those :func:`_head` tells apart): an unsigned integer,
a map of byte strings, a str and a byte string."""
V, KIND, RUN = range(3)  # the keys every message starts its schema with
TICK, OBJECTS = 3, 4  # a state message's next keys
COLUMN = 5  # the first of STATE_COLUMNS, in their order
STATE, RUN_ID = COLUMN + len(STATE_COLUMNS), COLUMN + len(STATE_COLUMNS) + 1  # expected values
CLASSES = RUN_ID + 1  # the first class name
KEYS = ("v", "kind", "run", "tick", "objects", *STATE_COLUMNS)
ITEMSIZE = np.array([dtype.itemsize for dtype in STATE_COLUMNS.values()], np.int64)
ANSWER_KEYS = ("v", "kind", "run", "agent", "tick", *ACTION_COLUMNS)
AGENT, ANSWER_TICK, ANSWER_COLUMN = 3, 4, 5  # an action message's keys after RUN
SIZE_BYTES = ACTION_COLUMNS["entries"].itemsize  # an answer's entry: one action byte, then these
# the pieces :func:`write` copies: the map's head up to the tick's key (without and with a
# joint field), the objects' key and map head, the joint field's key, then each class
# name, then each column's key
HEAD, HEAD_WITH_JOINT, OBJECTS_HEAD, JOINT_KEY, CLASS_KEYS = range(5)


class StateSchema:
    """What :func:`read` matches a state message of run ``run_id`` against, whose
    objects ``codec`` codes.

    ``names`` holds, one after the other, the message's keys (:data:`KEYS`), the values
    its ``kind`` and ``run`` must have, and the class names, each ending at its entry of
    ``ends``; ``form`` is the kind of each key's value and what it must be (see
    :func:`_fields`); ``classes`` is (count, bytes per code) per class. ``pieces``,
    ending at ``piece_ends``, are the packed parts :func:`write` copies (``HEAD`` ...
    ``CLASS_KEYS``).
    """

    def __init__(self, run_id: str, codec: StateCodec) -> None:
        self.names, self.ends = _concatenated([w.encode() for w in (*KEYS, "state", run_id, *codec.counts)])
        self.form = _form(
            (UINT, SCHEMA_VERSION), (STR, STATE), (STR, RUN_ID), (UINT, -1),
            (MAP, CLASSES, len(codec.counts)), *[(BIN,)] * len(STATE_COLUMNS),
        )  # fmt: skip
        self.classes = np.array(
            [(count, codec.dtype[name].itemsize) for name, count in codec.counts.items()], np.int64
        ).reshape(-1, 2)
        packer = msgpack.Packer()
        fixed = b"".join(
            packer.pack(w) for w in ("v", SCHEMA_VERSION, "kind", "state", "run", run_id, "tick")
        )
        self.pieces, self.piece_ends = _concatenated([
            packer.pack_map_header(len(KEYS)) + fixed,
            packer.pack_map_header(len(KEYS) + 1) + fixed,
            packer.pack("objects") + packer.pack_map_header(len(codec.counts)),
            packer.pack("joint"),
            *map(packer.pack, codec.counts),
            *map(packer.pack, STATE_COLUMNS),
        ])  # fmt: skip

    def size(self, entries: int, object_bytes: int, joint_bytes: int) -> int:
        """The most bytes a message of ``entries`` entries takes, whose objects take
        ``object_bytes`` an entry, with a joint field of at most ``joint_bytes``."""
        heads = 9 + 5 * (len(self.classes) + len(ITEMSIZE) + 1)  # the tick, the bin heads
        return len(self.pieces) + heads + entries * (int(ITEMSIZE.sum()) + object_bytes) + joint_bytes


class AnswerSchema:
    """Agent ``agent``'s action messages in run ``run_id``: what :func:`read_answer`
    matches them against (``names``, ending at ``ends``: :data:`ANSWER_KEYS`, then the
    values of ``kind``, ``run`` and ``agent``; ``form`` as in :class:`StateSchema`), and
    the pieces :func:`write_answer` copies (``pieces``, ending at ``piece_ends``: the
    map's head up to the tick's key, then each column's key)."""

    def __init__(self, run_id: str, agent: str) -> None:
        first_value = len(ANSWER_KEYS)
        self.names, self.ends = _concatenated([w.encode() for w in (*ANSWER_KEYS, "action", run_id, agent)])
        self.form = _form(
            (UINT, SCHEMA_VERSION), (STR, first_value), (STR, first_value + 1), (STR, first_value + 2),
            (UINT, -1), *[(BIN,)] * len(ACTION_COLUMNS),
        )  # fmt: skip
        packer = msgpack.Packer()
        fixed = ("v", SCHEMA_VERSION, "kind", "action", "run", run_id, "agent", agent)
        fields = len(fixed) // 2 + 1 + len(ACTION_COLUMNS)  # and the tick
        head = packer.pack_map_header(fields) + b"".join(map(packer.pack, (*fixed, "tick")))
        self.pieces, self.piece_ends = _concatenated([head, *map(packer.pack, ACTION_COLUMNS)])

    def size(self, entries: int) -> int:
        """The most bytes an answer to ``entries`` entries takes."""
        return (
            len(self.pieces)
            + 9
            + 5 * len(ACTION_COLUMNS)
            + entries * sum(d.itemsize for d in ACTION_COLUMNS.values())
        )


def _concatenated(words: list[bytes]) -> tuple[np.ndarray, np.ndarray]:
    """``words`` one after the other, and where each ends."""
    return np.frombuffer(b"".join(words), np.uint8), np.cumsum([len(w) for w in words]).astype(np.int64)


def _form(*keys: tuple[int, ...]) -> np.ndarray:
    """Per key, (kind, what it must be, how many): see :func:`_fields`."""
    return np.array([(*key, 0, 0)[:3] for key in keys], np.int64)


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


@kernel(inline=True)
def _fields(p, names, ends, form, spans):
    """Find the fields of msgpack map ``p``, whose keys are the words ``0 ..
    len(form) - 1`` of ``names``, each once and no other, and nothing after the map.
    Key k's value is of kind ``form[k, 0]``: a ``UINT``, which must be ``form[k, 1]``
    unless that is -1 (``spans[k, 0]`` gets it); a ``STR``, which must be the word
    ``form[k, 1]``; a ``BIN`` (``spans[k]``: where its bytes start and how many); a
    ``MAP`` whose keys are the ``form[k, 2]`` words from ``form[k, 1]`` on, each once,
    of ``BIN`` values (``spans[word]``: its bytes). Returns whether it is so."""
    n_keys = len(form)
    spans[:] = -1
    kind, size, i = _head(p, 0)
    if kind != MAP or size != n_keys:
        return False
    for _ in range(n_keys):
        kind, length, i = _head(p, i)
        if kind != STR or i + length > len(p):
            return False
        key = _which(p, i, length, names, ends, 0, n_keys)
        if key < 0 or spans[key, 0] >= 0:
            return False
        kind, value, i = _head(p, i + length)
        if kind != form[key, 0]:
            return False
        if kind == UINT:
            if form[key, 1] >= 0 and value != form[key, 1]:
                return False
            spans[key, 0] = value
        elif kind == MAP:
            first, count = form[key, 1], form[key, 2]
            if value != count:
                return False
            spans[key, 0] = i
            for _ in range(count):
                kind, length, i = _head(p, i)
                if kind != STR or i + length > len(p):
                    return False
                word = _which(p, i, length, names, ends, first, first + count)
                if word < 0 or spans[word, 0] >= 0:
                    return False
                kind, length, i = _head(p, i + length)
                if kind != BIN or i + length > len(p):
                    return False
                spans[word, 0], spans[word, 1] = i, length
                i += length
        else:
            if i + value > len(p):
                return False
            if kind == STR and _which(p, i, value, names, ends, form[key, 1], form[key, 1] + 1) < 0:
                return False
            spans[key, 0], spans[key, 1] = i, value
            i += value
    return i == len(p)


@kernel(inline=True)
def read(p, names, ends, form, classes, spans):
    """Find the fields of state message ``p`` (see :class:`StateSchema`): per key and
    class, ``spans`` gets where its bytes start and how many there are (the value itself
    for ``v`` and ``tick``). Returns the number of entries, or :data:`UNREAD`."""
    if not _fields(p, names, ends, form, spans):
        return UNREAD
    n = spans[COLUMN, 1] // ITEMSIZE[0]
    for c in range(len(ITEMSIZE)):
        if spans[COLUMN + c, 1] != n * ITEMSIZE[c]:
            return UNREAD
    for c in range(len(classes)):
        if spans[CLASSES + c, 1] != n * classes[c, 0] * classes[c, 1]:
            return UNREAD
    return n


@kernel(inline=True)
def read_answer(p, names, ends, form, spans):
    """Find the fields of action message ``p`` (see :class:`AnswerSchema`), as
    :func:`read` does. Returns the number of entries, or :data:`UNREAD`."""
    if not _fields(p, names, ends, form, spans):
        return UNREAD
    n = spans[ANSWER_COLUMN, 1]
    if spans[ANSWER_COLUMN + 1, 1] != SIZE_BYTES * n:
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


@kernel(inline=True)
def _copy(out, at, src, start, end):
    """``src[start:end]`` to ``out[at]`` on; returns where it ends."""
    for k in range(start, end):
        out[at + k - start] = src[k]
    return at + end - start


@kernel(inline=True)
def _piece(out, at, pieces, ends, w):
    return _copy(out, at, pieces, ends[w - 1] if w else 0, ends[w])


@kernel(inline=True)
def _big_endian(out, at, value, size):
    for k in range(size):
        out[at + k] = (value >> (8 * (size - 1 - k))) & 0xFF
    return at + size


@kernel(inline=True)
def _sized(out, at, value, code, widths):
    """``value`` after the first of msgpack's codes ``code``, ``code + 1``, ... (for 1,
    2, 4, then 8 bytes, ``widths`` of them) whose width holds it, as msgpack writes an
    unsigned int or a bin's length."""
    k = 0
    while k < widths - 1 and value >> (8 << k) != 0:
        k += 1
    out[at] = code + k
    return _big_endian(out, at + 1, value, 1 << k)


@kernel(inline=True)
def _uint_item(out, at, value):
    """msgpack's shortest form of unsigned ``value``."""
    if value <= 0x7F:
        out[at] = value
        return at + 1
    return _sized(out, at, value, 0xCC, 4)


@kernel(inline=True)
def _bin_head(out, at, length):
    return _sized(out, at, length, 0xC4, 3)


@kernel(inline=True)
def _bin(out, at, data):
    """``data``'s bytes as a msgpack bin."""
    raw = data.view(np.uint8)
    return _copy(out, _bin_head(out, at, len(raw)), raw, 0, len(raw))


@kernel(inline=True)  # into the fused engine's loop and the state message's writer
def gather(slots, first, episode, step, evaluation, done, reward, out_u4, out_u1, out_reward):  # fmt: skip
    """A tick's entries as a state message carries them: (trial, episode, step),
    (evaluation, done) and the reward of each trial in ``slots``."""
    for i in range(len(slots)):
        s = slots[i]
        out_u4[0, i], out_u4[1, i], out_u4[2, i] = s + first, episode[s], step[s]
        out_u1[0, i], out_u1[1, i] = evaluation[s], done[s]
        out_reward[i] = reward[s]


@kernel
def write(
    pieces, ends, tick, slots, first, episode, step, evaluation, done, reward, objects, last_joint, observes,
    with_joint, out,
):  # fmt: skip
    """The state message of tick ``tick`` for the trials ``slots`` into ``out`` (see
    :class:`StateSchema`; ``objects``: per class its codes' bytes, a row per slot; if
    ``with_joint``, the joint field: ``last_joint``'s row of each slot that ``observes``
    marks, in entry order), byte for byte what :func:`moomdp.core.protocol.encode`
    writes; returns its length."""
    n = len(slots)
    at = _uint_item(out, _piece(out, 0, pieces, ends, HEAD_WITH_JOINT if with_joint else HEAD), tick)
    at = _piece(out, at, pieces, ends, OBJECTS_HEAD)
    for c in range(len(objects)):
        codes = objects[c]
        width = codes.shape[1]
        at = _bin_head(out, _piece(out, at, pieces, ends, CLASS_KEYS + c), n * width)
        for i in range(n):
            for k in range(width):
                out[at + k] = codes[slots[i], k]
            at += width
    u4, u1, rewards = np.empty((3, n), np.uint32), np.empty((2, n), np.uint8), np.empty(n, np.float64)
    gather(slots, first, episode, step, evaluation, done, reward, u4, u1, rewards)
    column = CLASS_KEYS + len(objects)
    at = _bin(out, _piece(out, at, pieces, ends, column), u4[0])
    at = _bin(out, _piece(out, at, pieces, ends, column + 1), u4[1])
    at = _bin(out, _piece(out, at, pieces, ends, column + 2), u4[2])
    at = _bin(out, _piece(out, at, pieces, ends, column + 3), u1[0])
    at = _bin(out, _piece(out, at, pieces, ends, column + 4), rewards)
    at = _bin(out, _piece(out, at, pieces, ends, column + 5), u1[1])
    if with_joint:
        marked = 0
        for i in range(n):
            marked += observes[slots[i]]
        width = last_joint.shape[1]
        at = _bin_head(out, _piece(out, at, pieces, ends, JOINT_KEY), marked * width)
        for i in range(n):
            if observes[slots[i]]:
                for k in range(width):
                    out[at + k] = last_joint[slots[i], k]
                at += width
    return at


@kernel(inline=True)
def write_answer(pieces, ends, tick, actions, sizes, out):
    """An agent's action message (see :class:`AnswerSchema`) answering tick ``tick`` with
    ``actions`` and ``sizes`` into ``out``, byte for byte what
    :func:`moomdp.core.protocol.encode` writes; returns its length."""
    at = _uint_item(out, _piece(out, 0, pieces, ends, 0), tick)
    at = _bin(out, _piece(out, at, pieces, ends, 1), actions)
    return _bin(out, _piece(out, at, pieces, ends, 2), sizes)
