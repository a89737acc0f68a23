"""How the kernels, the core's ``@kernel`` functions, are compiled.

By default numba compiles each one just in time, and caches the machine code on disk.

An agent node asks for the ahead-of-time build instead, with :func:`load_ahead_of_time`.
That build is the extension module ``moomdp._kernels``. ``pip install`` compiles it
with ``numba.pycc`` when the machine has a C compiler (see :mod:`moomdp.aot`). Loading
it needs neither numba nor LLVM, whose modules and pages more than double an agent's
peak memory (docs/performance.md has the figures).

In that mode:
- each kernel named in :data:`EXPORTS` is the compiled module's function, behind a
  check of its arguments' types, since the compiled code trusts them;
- the other kernels stay plain Python. Only compiled code calls them on the hot path.

The build records a digest of the core's sources. A build older than the sources (an
editable install edited since) is not loaded, so both modes always run the same code.
"""

from __future__ import annotations

import hashlib
import importlib
from collections.abc import Callable
from operator import attrgetter, itemgetter
from pathlib import Path
from types import ModuleType
from typing import Any, NamedTuple

import numpy as np


class Arg(NamedTuple):
    """One argument of an exported kernel: a scalar (``ndim`` 0) or a C-contiguous
    array of ``dtype``; ``readonly`` arrays may come straight from a message buffer."""

    dtype: str
    ndim: int = 0
    readonly: bool = False


def array(dtype: str, ndim: int = 1, readonly: bool = False) -> Arg:
    return Arg(dtype, ndim, readonly)


INT, VOID = Arg("i8"), None
_column = array("u4", readonly=True)
_ro_u1, _ro_grid = array("u1", readonly=True), array("u1", 2, readonly=True)
_codes = array("u2", 2, readonly=True)  # objects as agent.CODE, whatever a class's width on the wire
_index, _keys, _owner, _free = array("i4"), array("i2", 2), array("i4"), array("i4")
# a tick's entries (agent.Entries) as they come from a message, and one agent's positions in them
_entries = (_column, _column, _column, _ro_u1, array("f8", readonly=True), _ro_u1, _codes)
_mine = array("i8", readonly=True)

_track, _generators = array("i8", 2), (array("u4", 2), array("i8"))  # agent.track; mt19937.streams
_table = (  # QTable.arrays()
    _keys,
    _owner,
    array("f8", 2),
    array("f8"),
    array("i2"),
    _index,
    array("i8"),
    _free,
    array("i8"),
    array("i4"),
    array("i4", 2),
    array("f8"),
    array("i4"),
)
_limits = array("i8")  # agent.limits
# the agent's ints, layout and floats, and the actions and sizes it writes
_learner = (array("i8"), array("i8", 2), array("f8"), array("u1"), array("u4"))

EXPORTS: dict[str, tuple[Arg | None, tuple[Arg, ...]]] = {
    "agent.check_entries": (INT, (*_entries, _mine, INT, INT, array("b1"), _track, _limits)),
    "agent.learn_entries": (VOID, (
        *_entries, _mine, _ro_grid, INT, _track, *_generators, *_table, *_learner,
    )),
    "agent.observe_entries": (INT, (
        *_entries, _mine, _ro_grid, INT, INT, array("b1"), _track, *_generators, *_table, _limits, *_learner,
    )),
    "qtable.rehash": (INT, (_index, _keys, _owner, INT)),
    "qtable.free_chains": (VOID, (array("i4"), array("i4", 2), array("i8"), array("i4"), array("i8"))),
    "qtable.add": (INT, (_index, _keys, _owner, array("i8"), _free, INT, array("i4"))),
    "qtable.find": (INT, (_index, _keys, _owner, INT, array("i4"))),
    "qtable.chain_entry": (
        INT, (array("i4"), array("i4", 2), array("f8"), array("i8"), array("i4"), INT, INT)
    ),
}  # fmt: skip
"""Per kernel ("module.function"), its result and arguments: the agent's entry points."""

AOT_MODULE = "moomdp._kernels"
STALE = "older than the sources"
_aot: ModuleType | None = None
_decorated = False


def source_digest() -> int:
    """A 63-bit digest of the core's sources, which the kernels are compiled from."""
    digest = hashlib.sha256()
    for path in sorted(Path(__file__).parent.rglob("*.py")):
        digest.update(str(path.relative_to(Path(__file__).parent)).encode() + b"\0" + path.read_bytes())
    return int.from_bytes(digest.digest()[:8], "little") >> 1


def built() -> tuple[ModuleType | None, str]:
    """The ahead-of-time module if it is built and up to date, else None and why not."""
    try:
        module = importlib.import_module(AOT_MODULE)
    except ImportError:
        return None, f"{AOT_MODULE} is not built (pip install compiles it where a C compiler is found)"
    if module.source_digest() != source_digest():
        return None, f"{AOT_MODULE} is {STALE} (pip install again to rebuild it)"
    return module, ""


def load_ahead_of_time() -> str:
    """Use the ahead-of-time kernels from now on, if they are built and up to date.

    Must run before any module with kernels is imported.

    Returns:
        "" when they are loaded, else why not (the kernels then compile just in time).
    """
    global _aot
    if _decorated:
        raise RuntimeError("load_ahead_of_time() must run before the kernels' modules are imported")
    _aot, why_not = built()
    return why_not


def ahead_of_time() -> bool:
    """Whether the kernels are the ahead-of-time ones."""
    return _aot is not None


def kernel(fn: Callable | None = None, *, inline: bool = False) -> Any:
    """Decorator: compile ``fn`` (``inline``: into its callers only) just in time,
    or take its ahead-of-time build; see the module docstring."""
    if fn is None:
        return lambda f: kernel(f, inline=inline)
    global _decorated
    _decorated = True
    name = f"{fn.__module__.rpartition('.')[2]}.{fn.__name__}"
    if _aot is not None:
        return _checked(getattr(_aot, name.replace(".", "_")), name) if name in EXPORTS else fn
    from numba import njit

    return njit(cache=True, inline="always" if inline else "never")(fn)


def _checked(compiled: Callable, name: str) -> Callable:
    """``compiled`` behind a check of its arguments against ``EXPORTS[name]``: an
    ahead-of-time kernel reads whatever memory it is given as the types it expects."""
    args = EXPORTS[name][1]
    scalars = [i for i, a in enumerate(args) if not a.ndim]
    arrays = [i for i, a in enumerate(args) if a.ndim]
    # compared in one C-level pass per call: a Python loop over 30-odd arguments cost
    # more than the call of a kernel with no entries to work on
    layout = attrgetter("dtype", "ndim", "flags.c_contiguous")
    expected = [(np.dtype(args[i].dtype), args[i].ndim, True) for i in arrays]
    pick = itemgetter(*arrays) if len(arrays) > 1 else lambda values: (values[arrays[0]],)

    def call(*values: Any) -> Any:
        try:
            ok = len(values) == len(args) and list(map(layout, pick(values))) == expected
        except AttributeError:  # not an array where one is expected
            ok = False
        if not ok or not all(isinstance(values[i], int | np.integer) for i in scalars):
            raise TypeError(f"{name}: {_mismatch(values, args)}")
        return compiled(*values)

    call.__name__ = call.__qualname__ = name
    return call


def _mismatch(values: tuple, args: tuple[Arg, ...]) -> str:
    """What is wrong with ``values`` as the arguments ``args``."""
    if len(values) != len(args):
        return f"takes {len(args)} arguments, not {len(values)}"
    for i, (value, arg) in enumerate(zip(values, args)):
        if arg.ndim:
            ok = (
                isinstance(value, np.ndarray)
                and value.dtype == arg.dtype
                and value.ndim == arg.ndim
                and value.flags.c_contiguous
            )
        else:
            ok = isinstance(value, int | np.integer)
        if not ok:
            return f"argument {i} is not {_describe(arg)}"
    return "bad arguments"


def _describe(arg: Arg) -> str:
    if not arg.ndim:
        return "an integer"
    return f"a C-contiguous {arg.ndim}-D {np.dtype(arg.dtype)} array"
