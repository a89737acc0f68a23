"""The ahead-of-time build of the agent's kernels, those its modules declare with
``@kernel(export=...)`` (:data:`moomdp.core.compiled.EXPORTS`), into the extension
module ``moomdp.learners._kernels``, by ``numba.pycc``.

``setup.py`` adds it to the package when a C compiler is found; ``python -m
moomdp.learners.aot DIR`` builds it by hand into DIR.
"""

from __future__ import annotations

import importlib
import sys
import warnings
from typing import Any

import numpy as np
from numba import from_dtype, types

from moomdp.core import compiled
from moomdp.core.compiled import AOT_MODULE, EXPORTS, Arg, Group, source_digest

with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # pycc is "pending deprecation", with no replacement yet
    from numba.pycc import CC


AGENT_MODULES = ("moomdp.learners.qtable", "moomdp.learners.agent")
"""The modules whose exported kernels an agent node calls."""


def _numba_type(arg: Arg | Group | None) -> Any:
    if arg is None:
        return types.none
    if isinstance(arg, Group):
        return types.Tuple(tuple(map(_numba_type, arg.fields)))
    scalar = from_dtype(np.dtype(arg.dtype))
    return types.Array(scalar, arg.ndim, "C", readonly=arg.readonly) if arg.ndim else scalar


def compiler() -> CC:
    """The pycc compiler of ``moomdp.learners._kernels``: every export under its name with dots
    made underscores, and ``source_digest()``, the digest of the sources it was built from."""
    cc = CC(AOT_MODULE.rpartition(".")[2])
    compiled.compile_from_sources()  # not the functions of a build already in place
    for module in AGENT_MODULES:
        importlib.import_module(module)
    for name, (result, args) in EXPORTS.items():
        module, _, function = name.rpartition(".")
        dispatcher = getattr(importlib.import_module(f"moomdp.{module}"), function)
        cc.export(name.replace(".", "_"), _numba_type(result)(*map(_numba_type, args)))(dispatcher.py_func)
    digest = source_digest()
    cc.export("source_digest", types.int64())(lambda: digest)
    return cc


if __name__ == "__main__":
    cc = compiler()
    cc.output_dir = sys.argv[1] if len(sys.argv) > 1 else "."
    cc.compile()
