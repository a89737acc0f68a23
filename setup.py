"""Adds ``moomdp.learners._kernels``, the agent's kernels compiled ahead of time
(:mod:`moomdp.learners.aot`), where the machine has a C compiler. Without one the package
installs all the same, and numba compiles the kernels just in time. The project's
metadata is in pyproject.toml."""

import os
import sys

from setuptools import setup

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


def kernels() -> list:
    try:
        from moomdp.learners.aot import compiler

        extension = compiler().distutils_extension()
    except Exception as exc:  # a build without the kernels still gives a working package
        print(f"moomdp: kernels not compiled ahead of time ({exc}); numba compiles them just in time")
        return []
    extension.optional = True  # no C compiler: build the package without it
    return [extension]


setup(ext_modules=kernels())
