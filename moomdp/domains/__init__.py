"""The built-in domains, one per module (``goldmine/`` a package of its own), and the
registry every domain is found through: ``register``, ``get``, ``names``, ``make``
(:mod:`moomdp.core.registry`)."""

from moomdp.core.registry import DomainError, describe, get, make, names, parameter_docs, params, register

__all__ = ["DomainError", "describe", "get", "make", "names", "params", "parameter_docs", "register"]
