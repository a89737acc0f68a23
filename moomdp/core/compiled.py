"""How the kernels, the core's ``@kernel`` functions, are compiled.

The agent's entry points, the kernels declared with ``export`` (:data:`EXPORTS`), have an
ahead-of-time build: the extension module ``moomdp.learners._kernels``, which ``pip
install`` compiles with ``numba.pycc`` when the machine has a C compiler (see
:mod:`moomdp.learners.aot`). Where it is built and up to date, each exported kernel is
the compiled module's function, behind a check of its arguments' types, since the
compiled code trusts them; the learners' kernels, the largest, then never compile in a
process, which would take minutes on a fresh install. The other kernels are compiled by
numba just in time, with the machine code cached on disk; a kernel compiled just in
time that calls an exported one calls the exported one's Python function compiled just
in time (a numba ``overload`` of the checked function), cached on disk once for all its
callers. Without the build, every kernel compiles just in time.

An agent node asks for more with :func:`load_ahead_of_time`: the kernels other than the
exported ones stay plain Python, since only compiled code calls them on the hot path, so
the process needs neither numba nor LLVM, whose modules and pages more than double an
agent's peak memory (docs/performance.md has the figures).

The build records a digest of the package's sources. A build older than the sources (an
editable install edited since) is not loaded, so every mode always runs the same code.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import inspect
import types
from collections.abc import Callable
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


class Group(NamedTuple):
    """An argument that is a tuple (a NamedTuple, on the Python side) of ``fields``."""

    fields: tuple[Arg, ...]


def array(dtype: str, ndim: int = 1, readonly: bool = False) -> Arg:
    return Arg(dtype, ndim, readonly)


def group(names: type[tuple], **fields: Arg) -> Group:
    """The :class:`Group` of NamedTuple class ``names``, a field's Arg given by its name."""
    if tuple(fields) != names._fields:  # type: ignore[attr-defined]
        raise TypeError(f"{names.__name__}: give the fields {names._fields}")  # type: ignore[attr-defined]
    return Group(tuple(fields.values()))


INT, FLOAT, VOID = Arg("i8"), Arg("f8"), None
_SCALAR = {"i": int | np.integer, "f": float | int | np.floating}  # by dtype kind: what a scalar may be
Signature = tuple[Arg | None, tuple[Arg | Group, ...]]

EXPORTS: dict[str, Signature] = {}
"""Per exported kernel ("package.module.function" within moomdp), its result and
arguments, as its ``@kernel(export=...)`` declares them: the agent's entry points."""

AOT_MODULE = "moomdp.learners._kernels"
_NOTHING = object()  # what no argument is
STALE = "older than the sources"
_aot: ModuleType | None = None  # the build, in an agent's process (load_ahead_of_time)
_exports: tuple[ModuleType | None] | None = None  # the build the exported kernels come from, once looked up
_decorated = False


def source_digest() -> int:
    """A 63-bit digest of the package's sources, which the kernels are compiled from."""
    digest = hashlib.sha256()
    package = Path(__file__).parents[1]
    for path in sorted(package.rglob("*.py")):
        digest.update(str(path.relative_to(package)).encode() + b"\0" + path.read_bytes())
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


def compile_from_sources() -> None:
    """Compile every kernel from its Python source, ignoring any build: what the
    ahead-of-time builder itself does. Must run before an exported kernel is declared."""
    global _exports
    if EXPORTS and _exports != (None,):
        raise RuntimeError("compile_from_sources() must run before the agent's kernels are declared")
    _exports = (None,)


def ahead_of_time() -> bool:
    """Whether this is an agent's process that loaded the ahead-of-time kernels."""
    return _aot is not None


def kernel(fn: Callable | None = None, *, inline: bool = False, export: Signature | None = None) -> Any:
    """Decorator: compile ``fn`` (``inline``: into its callers only) just in time,
    or take its ahead-of-time build; see the module docstring. ``export``, its result
    and arguments, makes it one of the agent's entry points (:data:`EXPORTS`)."""
    if fn is None:
        return lambda f: kernel(f, inline=inline, export=export)
    global _decorated, _exports
    _decorated = True
    name = f"{fn.__module__.removeprefix('moomdp.')}.{fn.__name__}"
    if export is not None:
        EXPORTS[name] = export
    if _aot is not None:
        return _checked(getattr(_aot, name.replace(".", "_")), name, export) if export else fn
    if export is not None:
        if _exports is None:
            _exports = (built()[0],)
        if _exports[0] is not None:
            from numba.extending import overload

            call = _checked(getattr(_exports[0], name.replace(".", "_")), name, export)
            keyed = keyed_by_sources(fn)  # what compiled code calls for it, compiled once on disk
            overload(call, strict=False, jit_options={"cache": True})(lambda *args: keyed)
            return call
    from numba import njit

    return njit(cache=True, inline="always" if inline else "never")(fn)


def keyed_by_sources(fn: Callable) -> Callable:
    """A copy of ``fn`` whose entries in numba's disk cache are named by the digest of the
    package's sources: numba keys them by the function's own file alone, so an entry
    would outlive an edit of a kernel it calls in another file."""
    copy = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__, fn.__defaults__, fn.__closure__)
    copy.__qualname__ = f"{fn.__qualname__}_{source_digest():x}"
    return copy


@functools.cache
def kernel_with(keyed_by: Callable[[str], Callable], step_kernel: Callable) -> Callable:
    """The kernel of the function ``keyed_by(identity)`` returns, which calls the
    domain's compiled transition ``step_kernel`` as its global ``step_kernel``.

    numba keys a kernel's code on disk by its arguments' types and its closure's values,
    and keys a compiled function among them by the object, which is new in every
    process: a kernel that took the domain's kernel as an argument, or closed over it,
    would compile again in every process and add an entry to the cache each time. So the
    domain's kernel is a global of the function, which is not part of the key, and the
    closure holds what identifies it instead: its name and the digests of the package's
    sources and of its own module, so that an edited source compiles anew."""
    module = Path(inspect.getfile(step_kernel.py_func)).read_bytes()
    identity = (
        f"{step_kernel.__module__}.{step_kernel.__name__} {source_digest():x} "
        f"{hashlib.sha256(module).hexdigest()}"
    )
    proto = keyed_by(identity)
    scope = {**proto.__globals__, "step_kernel": step_kernel}
    return kernel(types.FunctionType(proto.__code__, scope, proto.__name__, None, proto.__closure__))


def _checked(compiled: Callable, name: str, signature: Signature) -> Callable:
    """``compiled`` behind a check of its arguments against ``signature``: an
    ahead-of-time kernel reads whatever memory it is given as the types it expects.

    An argument that is one of the objects that passed at its place in the last calls
    (the learners of a loopback run call in turn) is not checked again: an array keeps
    its dtype, dimensions and layout for life (growing in place keeps all three) and a
    tuple its items, so a call pays only for what is new in it (a tick's entries), not
    for the Q-table's and the learner's arrays every tick."""
    args = signature[1]
    passed: list[Any] = [_NOTHING] * len(args)
    known: list[dict[int, Any]] = [{} for _ in args]  # per place, by id: the last objects that passed

    def call(*values: Any) -> Any:
        if len(values) != len(args):
            raise TypeError(f"{name}: takes {len(args)} arguments, not {len(values)}")
        for i, value in enumerate(values):
            if value is not passed[i]:
                if known[i].get(id(value)) is not value:
                    if not _fits(value, args[i]):
                        raise TypeError(f"{name}: {_mismatch(values, args)}")
                    if len(known[i]) >= KNOWN:
                        known[i].clear()
                    known[i][id(value)] = value
                passed[i] = value
        return compiled(*values)

    call.__name__ = call.__qualname__ = name
    call.unchecked, call.signature = compiled, signature  # type: ignore[attr-defined]
    return call


def bind(kernel: Callable, *fixed: Any) -> Callable:
    """``kernel`` with its last arguments ``fixed``: ``bind(kernel, *fixed)(*free)`` is
    ``kernel(*free, *fixed)``, for a hot path that hands a kernel the same persistent
    arrays every call.

    For a kernel run from its ahead-of-time build, ``fixed`` is checked here, once, and
    the free arguments are not checked at all: the caller makes them of the kernel's
    types itself (a fresh ``np.frombuffer`` of bytes is a C-contiguous 1-D array of its
    dtype), and pays for neither check. A kernel compiled by numba keeps its
    dispatcher's typing of every call. Bind again when a fixed argument is replaced
    (growing in place keeps it).

    Raises:
        TypeError: ``fixed`` does not fit the kernel's last arguments.
    """
    unchecked = getattr(kernel, "unchecked", None)
    if unchecked is None:  # compiled by numba
        unchecked = kernel
    else:
        args = kernel.signature[1]
        n_free = len(args) - len(fixed)
        if n_free < 0:
            raise TypeError(f"{kernel.__name__}: takes {len(args)} arguments, not {len(fixed)}")
        why = _mismatch(fixed, args[n_free:])
        if why:
            raise TypeError(f"{kernel.__name__}: of its arguments from argument {n_free} on, {why}")
    return lambda *free: unchecked(*free, *fixed)


KNOWN = 4
"""Objects remembered per place as checked, at most: one per learner of a loopback run's
nodes, and one more (those it keeps alive are a Q-table's replaced indexes, at most)."""


def _mismatch(values: tuple, args: tuple[Arg | Group, ...]) -> str:
    """What is wrong with ``values`` as the arguments ``args``."""
    if len(values) != len(args):
        return f"takes {len(args)} arguments, not {len(values)}"
    for i, (value, arg) in enumerate(zip(values, args)):
        if isinstance(arg, Group):
            if not isinstance(value, tuple) or len(value) != len(arg.fields):
                return f"argument {i} is not a tuple of {len(arg.fields)}"
            why = _mismatch(value, arg.fields)
            if why:
                return f"argument {i}: {why}"
        elif not _fits(value, arg):
            return f"argument {i} is not {_describe(arg)}"
    return ""


def _fits(value: Any, arg: Arg | Group) -> bool:
    if isinstance(arg, Group):
        fields = arg.fields
        return isinstance(value, tuple) and len(value) == len(fields) and all(map(_fits, value, fields))
    if not arg.ndim:
        return isinstance(value, _SCALAR[np.dtype(arg.dtype).kind])
    return (
        isinstance(value, np.ndarray)
        and value.dtype == arg.dtype
        and value.ndim == arg.ndim
        and value.flags.c_contiguous
    )


def _describe(arg: Arg) -> str:
    if not arg.ndim:
        return "an integer" if np.dtype(arg.dtype).kind == "i" else "a number"
    return f"a C-contiguous {arg.ndim}-D {np.dtype(arg.dtype)} array"
